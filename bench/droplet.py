"""Surface tension as physics: droplets in zero gravity, at several radii. For each: the interior
pressure of the relaxed droplet (Laplace: dp = 2 sigma / R), both the equation of state's and the
mechanical (virial) one of all the forces (sphcore.validation.virial_pressure), the surface's
energy per unit area (the kinetic energy the oscillation trades for area,
sphcore.validation.surface_energy_sigma) and the mode-2 oscillation frequency (Rayleigh:
omega^2 = 8 sigma / (rho R^3)), each turned into a sigma; they agree where the model is a
capillary surface. The last column holds the frequency against Rayleigh's for the energy's sigma
(issue 6's 15%). bench/NOTES.md discusses the figures.

    python bench/droplet.py [--backend auto|cpu|cuda] [--radii 4.5,6,7.5] [--gamma 1.0]
                            [--pressure-force seed|monaghan] [--push 0.2] [--no-append]

A droplet (sphcore.validation.relaxed_droplet): the seed's lattice (spacing 0.01 m, h = 0.02 m) cut
to a ball of R spacings, jittered by a quarter spacing, relaxed 0.6 s at viscosity 1 (and 0.2 s
more while its interior pressures are measured), then given the mode-2 velocity field
v = A (-x/2, -y/2, z) (validation.mode2_oscillation; push 0.2: about 20% deformation) and run 2.5 s
at viscosity 0.3; the frequency is taken from the zero crossings of <z^2> - (<x^2> + <y^2>) / 2
about its late mean.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import report  # noqa: E402

import sphcore  # noqa: E402
from sphcore import _core, validation  # noqa: E402

def measure(backend: str, spacings: float, gamma: float, pressure_force: str, push: float) -> list:
    t0 = time.perf_counter()
    sim, r_vol = validation.relaxed_droplet(spacings, gamma, backend, pressure_force=pressure_force)
    n = sim.n_particles
    pressures, virials = [], []
    for _ in range(20):
        sim.advance(0.01)
        xs = sim.positions
        inner = np.linalg.norm(xs - xs.mean(axis=0), axis=1) < 0.5 * r_vol
        pressures.append(float(sim.pressures[inner].mean()))
        virials.append(validation.virial_pressure(sim, xs.mean(axis=0), 0.5 * r_vol))
    p_in = float(np.mean(pressures))
    p_virial = float(np.mean(virials))
    wave = validation.mode2_oscillation(sim, r_vol, push=push, duration=2.5, sample=0.002, crossings=7)
    sigma_laplace = p_in * r_vol / 2
    sigma_virial = p_virial * r_vol / 2
    omega, sigma_energy = wave["omega"], wave["sigma_energy"]
    return [sim.backend, pressure_force, f"{spacings:g}", f"{n:,}", f"{gamma:g}", f"{p_in:.0f}", f"{sigma_laplace:.2f}",
            f"{p_virial:.1f}", f"{sigma_virial:.2f}", f"{sigma_energy:.2f}", f"{omega:.2f}", f"{wave['sigma_rayleigh']:.2f}",
            f"{omega / wave['omega_rayleigh']:.3f}", f"{time.perf_counter() - t0:.1f}"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backend", default="auto")
    ap.add_argument("--radii", default="4.5,6,7.5", help="droplet radii in spacings")
    ap.add_argument("--gamma", type=float, default=1.0)
    ap.add_argument("--pressure-force", default="seed", choices=("seed", "monaghan"))
    ap.add_argument("--push", type=float, default=0.2,
                    help="the mode-2 flow's strength, in units of 8 N/m per gamma's frequency (0.2: ~20%% deformation)")
    ap.add_argument("--no-append", action="store_true", help="print only; do not append to RESULTS.md")
    args = ap.parse_args(argv)
    rows = [measure(args.backend, float(r), args.gamma, args.pressure_force, args.push) for r in args.radii.split(",")]
    table = report.markdown_table(["backend", "pressure force", "R (spacings)", "particles", "gamma", "interior EOS p (Pa)",
                                   "sigma, Laplace of EOS p (N/m)", "interior virial P (Pa)",
                                   "sigma, Laplace of virial P (N/m)", "sigma, surface energy (N/m)",
                                   "omega, mode 2 (rad/s)", "sigma, Rayleigh of omega (N/m)",
                                   "omega / Rayleigh's for the surface energy's sigma", "wall s"], rows)
    print(table)
    backend = rows[0][0]
    device = (f"GPU: {_core.cuda_device_name()}" if sphcore.backends()["cuda"]["usable"] and args.backend != "cpu"
              else f"CPU: {report.cpu_name()}")
    if not args.no_append:
        report.append_results("Surface tension: droplets (bench/droplet.py)", device, table,
                              notes=f"backend {backend}; spacing 0.01 m, h = 0.02 m, k = 200, rho0 = 1000; push {args.push:g}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
