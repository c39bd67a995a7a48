"""What the pressure solver costs and gives: the collapsing water block (bench/backends.py's
block_scene) run for the same simulated time with WCSPH (the seed's equation of state, the CFL
step with its speed of sound) and DFSPH at several tolerances (no speed of sound: longer steps,
each dearer), all adaptive. Per variant: steps, mean dt, ms/step, DFSPH's mean iterations a step
(density, divergence), wall time per simulated second, and the compression (rho / rho0 - 1) at
the end: its 99th percentile and largest.

    python bench/pressure_solver.py [--backends cpu,cuda] [--cpu-size 8000] [--cuda-size 1000000]
                                    [--duration 0.1] [--no-append]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import report  # noqa: E402
from backends import block_scene  # noqa: E402

import sphcore  # noqa: E402

# (label, scene changes); the largest step 4 ms: DFSPH's CFL limit then sets it
VARIANTS = [("WCSPH, k = 200", {"pressure_solver": "wcsph"})] + [
    (f"DFSPH, tolerance {tol:g}", {"pressure_solver": "dfsph", "dfsph": {"density_tolerance": tol,
                                                                          "divergence_tolerance": tol}})
    for tol in (1e-3, 1e-4)]  # 0.01 threw particles at up to 37 m/s in the square column (bench/NOTES.md)


def measure(backend: str, n: int, duration: float) -> list[list]:
    rows = []
    for label, changes in VARIANTS:
        scene = block_scene(n).replace(time_stepping="adaptive", time_step=0.004, wall_boundary="analytic", **changes)
        sim = sphcore.Solver(scene, backend=backend)
        sim.advance(0.02)  # warm-up (CUDA: graphs captured), past the first steps' transient
        steps0 = sim.steps
        totals0 = sim.pressure_solve_stats
        t0 = time.perf_counter()
        sim.advance(duration)
        wall = time.perf_counter() - t0
        steps = sim.steps - steps0
        totals = sim.pressure_solve_stats
        iterations = "-" if changes["pressure_solver"] == "wcsph" else "{:.1f} / {:.1f}".format(
            *((totals[f"{s}_iterations_total"] - totals0[f"{s}_iterations_total"]) / steps for s in ("density", "divergence")))
        excess = sim.densities / scene.rest_density - 1  # compression: what the solvers hold down
        rho_err = f"{np.percentile(excess, 99):.4f} / {excess.max():.4f}"
        rows.append([backend, f"{sim.n_particles:,}", label, steps, f"{1e3 * duration / steps:.3f}",
                     f"{1e3 * wall / steps:.3f}", iterations, f"{wall / duration:.2f}", rho_err])
        print(" | ".join(str(c) for c in rows[-1]), flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backends", default="cpu,cuda")
    ap.add_argument("--cpu-size", type=int, default=8000)
    ap.add_argument("--cuda-size", type=int, default=1_000_000)
    ap.add_argument("--duration", type=float, default=0.1, help="simulated seconds timed per variant")
    ap.add_argument("--no-append", action="store_true", help="print only; do not append to RESULTS.md")
    args = ap.parse_args(argv)
    backends = [b for b in args.backends.split(",") if b]
    usable = sphcore.backends()
    rows = []
    for b in backends:
        if not usable[b]["usable"]:
            print(f"{b}: not usable ({usable[b]['why']}); skipped")
            continue
        rows += measure(b, args.cpu_size if b == "cpu" else args.cuda_size, args.duration)
    header = ["backend", "particles", "pressure solver", "steps", "mean dt ms", "ms/step",
              "iterations (density / divergence)", "wall s per simulated s", "compression p99 / max"]
    table = report.markdown_table(header, rows)
    print(table)
    if not args.no_append and rows:
        info = sphcore.build_info()
        devices = "; ".join(f"CPU: {report.cpu_name()}, {info['openmp_threads']} OpenMP threads" if b == "cpu"
                            else f"CUDA: {sphcore.solver._core.cuda_device_name()}" for b in backends if usable[b]["usable"])
        report.append_results("Pressure solvers: WCSPH against DFSPH (bench/pressure_solver.py)", devices, table,
                              f"block scene, analytic walls, adaptive steps (at most 4 ms), {args.duration} s simulated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
