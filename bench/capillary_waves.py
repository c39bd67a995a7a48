"""Surface tension from standing waves on a pool (a route to sigma apart from the droplet's
oscillation, for issue 6): linear gravity-capillary waves obey
    omega^2 = (g k + sigma k^3 / rho) tanh(k H),    k = n pi / L (mode n between the end walls).
Each mode runs twice, with surface tension (gamma) and without: the run without it measures this
resolution's own gravity-wave frequency omega_0, so that
    sigma = (omega^2 - omega_0^2) rho / (k^3 tanh(k H))
takes out the gravity part's discretisation error (the first-order part, at least). Where the
model is a capillary surface, sigma is the same for every mode; bench/NOTES.md discusses it.

    python bench/capillary_waves.py [--backend auto|cpu|cuda] [--modes 2,3,4] [--gamma 1.0]
                                    [--length 0.3] [--width 0.08] [--depth 12] [--no-append]

The pool: the hydrostatic tank's fluid as the accuracy sweep steps it (validation.hydrostatic_scene:
WCSPH, k = 392, viscosity 1, artificial viscosity 0.1), with analytic walls and Monaghan's pressure
force, on the seed's lattice (spacing 0.01 m, h = 0.02 m), settled 2.5 s, then given mode n's
potential-flow velocity (surface amplitude 0.6 spacings) and run at viscosity 0.1; omega is
taken from the zero crossings of the velocity's projection on the mode.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import report  # noqa: E402

import sphcore  # noqa: E402
from sphcore import _core  # noqa: E402
from sphcore import validation  # noqa: E402

SPACING = 0.01
G = 9.81
RHO = 1000.0
SIGMA_PER_GAMMA = 9.0  # a guess (bench/NOTES.md: 8-10 N/m per unit gamma) for the first period's length


def pool_scene(gamma: float, viscosity: float, length: float, width: float, depth: int) -> sphcore.Scene:
    effects = ["gravity", "viscosity", "artificial_viscosity"] + (["surface_tension"] if gamma > 0 else [])
    tension = {"surface_tension": gamma} if gamma > 0 else {}
    return validation.hydrostatic_scene(round(validation.HYDROSTATIC_DEPTH / SPACING)).replace(
        effects=effects, viscosity=viscosity, box_min=[0.0] * 3, box_max=[length, 0.4, width],
        wall_boundary="analytic", pressure_force="monaghan",
        block=[dict(min=[0.5 * SPACING] * 3, count=[round(length / SPACING), depth, round(width / SPACING)],
                    spacing=SPACING)], **tension)


def mode_shape(x: np.ndarray, k: float) -> np.ndarray:
    """grad phi of the standing wave phi = cos(k x) cosh(k y) (the floor at y = 0), (N, 3)."""
    return np.stack([-k * np.sin(k * x[:, 0]) * np.cosh(k * x[:, 1]),
                     k * np.cos(k * x[:, 0]) * np.sinh(k * x[:, 1]), np.zeros(len(x))], axis=1)


def frequency(backend: str, gamma: float, mode: int, length: float, width: float, depth: int) -> dict:
    settle = sphcore.Solver(pool_scene(gamma, 1.0, length, width, depth), backend=backend)
    settle.advance(2.5)
    x = settle.positions.astype(np.float64)
    h_water = len(x) * SPACING**3 / (length * width)  # the depth the mass fills at rest density
    k = mode * math.pi / length
    omega_guess = math.sqrt((G * k + SIGMA_PER_GAMMA * gamma * k**3 / RHO) * math.tanh(k * h_water))
    # surface velocity amplitude omega a, a = 0.6 spacings: linear (k a <= 0.25 for these modes)
    scale = 0.6 * SPACING * omega_guess / (k * math.sinh(k * h_water))
    v = scale * mode_shape(x, k)
    run = sphcore.Solver(pool_scene(gamma, 0.1, length, width, depth), backend=backend,
                         positions=x.astype(np.float32), velocities=v.astype(np.float32))
    period = 2 * math.pi / omega_guess
    ts, qs = [], []
    while run.time < 4 * period:
        run.advance(period / 40)
        shape = mode_shape(run.positions.astype(np.float64), k)
        ts.append(run.time)
        qs.append(float(np.einsum("ij,ij->", run.velocities.astype(np.float64), shape)))
    # the first crossings, before the wave has decayed into the settled pool's noise
    omega = validation.oscillation_frequency(ts, qs)
    return {"k": k, "depth": h_water, "omega": omega, "particles": len(x)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backend", default="auto", choices=("auto", "cpu", "cuda"))
    ap.add_argument("--modes", default="2,3,4")
    ap.add_argument("--gamma", type=float, default=1.0)
    ap.add_argument("--length", type=float, default=0.3, help="pool length along x [m]")
    ap.add_argument("--width", type=float, default=0.08, help="pool width along z [m]")
    ap.add_argument("--depth", type=int, default=12, help="water depth in spacings")
    ap.add_argument("--no-append", action="store_true", help="print only; do not append to RESULTS.md")
    args = ap.parse_args(argv)
    if not args.gamma > 0:
        ap.error(f"--gamma must be > 0, got {args.gamma}")
    modes = [int(m) for m in args.modes.split(",")]
    if any(m < 1 for m in modes):
        ap.error(f"--modes must be positive integers, got {args.modes!r}")
    backend = args.backend
    if backend == "auto":
        backend = "cuda" if sphcore.backends()["cuda"]["usable"] else "cpu"
    rows = []
    for mode in modes:
        t0 = time.perf_counter()
        wet = frequency(backend, args.gamma, mode, args.length, args.width, args.depth)
        dry = frequency(backend, 0.0, mode, args.length, args.width, args.depth)
        k, th = wet["k"], math.tanh(wet["k"] * wet["depth"])
        omega_theory = math.sqrt(G * k * th)
        sigma = (wet["omega"] ** 2 - dry["omega"] ** 2) * RHO / (k**3 * th)
        rows.append([backend, mode, f"{2 * args.length / mode:.3f}", f"{wet['particles']:,}", f"{args.gamma:g}",
                     f"{dry['omega']:.2f}", f"{omega_theory:.2f}", f"{dry['omega'] / omega_theory - 1:+.3f}",
                     f"{wet['omega']:.2f}", f"{sigma:.2f}", f"{time.perf_counter() - t0:.1f}"])
    table = report.markdown_table(["backend", "mode", "wavelength (m)", "particles", "gamma",
                                   "omega_0, no tension (rad/s)", "omega_0, linear theory", "omega_0 error",
                                   "omega, with tension", "sigma (N/m)", "wall s"], rows)
    print(table)
    device = f"GPU: {_core.cuda_device_name()}" if backend == "cuda" else f"CPU: {report.cpu_name()}"
    if not args.no_append:
        report.append_results("Surface tension: capillary waves (bench/capillary_waves.py)", device, table,
                              notes=f"pool {args.length} x {args.width} m, {args.depth} spacings deep; "
                                    "spacing 0.01 m, h = 0.02 m.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
