"""Surface tension as physics: droplets in zero gravity, at several radii. For each: the interior
pressure of the relaxed droplet (Laplace: dp = 2 sigma / R), both the equation of state's and the
mechanical (virial) one of all the forces (sphcore.validation.virial_pressure), and the mode-2
oscillation frequency (Rayleigh: omega^2 = 8 sigma / (rho R^3)), each turned into a sigma; they
agree where the model is a capillary surface. bench/NOTES.md discusses the figures.

    python bench/droplet.py [--backend auto|cpu|cuda] [--radii 4.5,6,7.5] [--gamma 1.0]
                            [--pressure-force seed|monaghan] [--no-append]

A droplet: the seed's lattice (spacing 0.01 m, h = 0.02 m) cut to a ball of R spacings, jittered by
a quarter spacing, relaxed 0.6 s at viscosity 1, then given the mode-2 velocity field
v = A (-x/2, -y/2, z) (about 10% deformation) and run 2.5 s at viscosity 0.3; the frequency is taken
from the zero crossings of <z^2> - (<x^2> + <y^2>) / 2 about its late mean.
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
from sphcore.validation import oscillation_frequency, virial_pressure  # noqa: E402

SPACING = 0.01


def droplet_scene(radius: float, gamma: float, viscosity: float, pressure_force: str) -> sphcore.Scene:
    side = 4 * radius + 0.2
    return sphcore.load_scene("seed_cube").replace(pressure_force=pressure_force,
        gravity=[0.0, 0.0, 0.0], effects=["viscosity", "surface_tension"], viscosity=viscosity,
        surface_tension=gamma, clamp_negative_pressure=True, box_min=[0.0] * 3, box_max=[side] * 3,
        time_step=4e-4, precision="float32", block=[dict(min=[0.05] * 3, count=[2, 2, 2], spacing=SPACING)])


def droplet(radius: float, centre: float, seed: int = 1) -> np.ndarray:
    g = np.arange(-radius, radius + 1e-9, SPACING)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    x = x[np.linalg.norm(x, axis=1) <= radius]
    return x + centre + np.random.default_rng(seed).uniform(-0.25 * SPACING, 0.25 * SPACING, x.shape)


def measure(backend: str, spacings: float, gamma: float, pressure_force: str) -> list:
    radius = spacings * SPACING
    relax = droplet_scene(radius, gamma, 1.0, pressure_force)
    centre = 0.5 * relax.box_max[0]
    x = droplet(radius, centre)
    n = len(x)
    r_vol = (n * SPACING**3 * 3 / (4 * math.pi)) ** (1 / 3)
    t0 = time.perf_counter()
    sim = sphcore.Solver(relax, backend=backend, positions=x, velocities=np.zeros_like(x))
    sim.advance(0.6)
    pressures, virials = [], []
    for _ in range(20):
        sim.advance(0.01)
        xs = sim.positions
        inner = np.linalg.norm(xs - xs.mean(axis=0), axis=1) < 0.5 * r_vol
        pressures.append(float(sim.pressures[inner].mean()))
        virials.append(virial_pressure(sim, xs.mean(axis=0), 0.5 * r_vol))
    p_in = float(np.mean(pressures))
    p_virial = float(np.mean(virials))
    xs = sim.positions
    d = xs - xs.mean(axis=0)
    omega_guess = math.sqrt(8 * 8.0 * gamma / (1000 * r_vol**3))  # ~8 N/m per unit gamma (NOTES)
    amplitude = 0.1 * omega_guess
    v = amplitude * np.stack([-d[:, 0] / 2, -d[:, 1] / 2, d[:, 2]], axis=1)
    run = sphcore.Solver(droplet_scene(radius, gamma, 0.3, pressure_force), backend=backend, positions=xs, velocities=v)
    ts, qs = [], []
    while run.time < 2.5 - 1e-9:
        run.advance(0.002)
        d = run.positions - run.positions.mean(axis=0)
        ts.append(run.time)
        qs.append(float((d[:, 2] ** 2).mean() - 0.5 * ((d[:, 0] ** 2).mean() + (d[:, 1] ** 2).mean())))
    t, q = np.array(ts), np.array(qs)
    q = q - q[len(q) // 2:].mean()
    omega = oscillation_frequency(t, q, crossings=7)
    sigma_laplace = p_in * r_vol / 2
    sigma_virial = p_virial * r_vol / 2
    sigma_rayleigh = omega**2 * 1000 * r_vol**3 / 8
    return [backend, pressure_force, f"{spacings:g}", f"{n:,}", f"{gamma:g}", f"{p_in:.0f}", f"{sigma_laplace:.2f}", f"{p_virial:.1f}",
            f"{sigma_virial:.2f}", f"{omega:.2f}", f"{sigma_rayleigh:.2f}", f"{sigma_rayleigh / sigma_virial:.2f}",
            f"{time.perf_counter() - t0:.1f}"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backend", default="auto")
    ap.add_argument("--radii", default="4.5,6,7.5", help="droplet radii in spacings")
    ap.add_argument("--gamma", type=float, default=1.0)
    ap.add_argument("--pressure-force", default="seed", choices=("seed", "monaghan"))
    ap.add_argument("--no-append", action="store_true", help="print only; do not append to RESULTS.md")
    args = ap.parse_args(argv)
    rows = [measure(args.backend, float(r), args.gamma, args.pressure_force) for r in args.radii.split(",")]
    table = report.markdown_table(["backend", "pressure force", "R (spacings)", "particles", "gamma", "interior EOS p (Pa)",
                                   "sigma, Laplace of EOS p (N/m)", "interior virial P (Pa)",
                                   "sigma, Laplace of virial P (N/m)", "omega, mode 2 (rad/s)",
                                   "sigma, Rayleigh (N/m)", "Rayleigh / virial Laplace", "wall s"], rows)
    print(table)
    backend = rows[0][0]
    device = (f"GPU: {_core.cuda_device_name()}" if sphcore.backends()["cuda"]["usable"] and args.backend != "cpu"
              else f"CPU: {report.cpu_name()}")
    if not args.no_append:
        report.append_results("Surface tension: droplets (bench/droplet.py)", device, table,
                              notes=f"backend {backend}; spacing 0.01 m, h = 0.02 m, k = 200, rho0 = 1000.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
