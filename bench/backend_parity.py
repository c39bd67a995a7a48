"""Where the CPU and CUDA backends part: steps a setting of the accuracy sweep on both, one step at a
time, and reports the first step after which positions, velocities, densities, pressures, DFSPH's
warm starts, the clock or the solve's statistics differ in any bit; then replays that step on both
from the CPU's checkpoint of the step before (same state in, same bits out?), saves both states
and prints how the difference grows. A second CUDA solver beside the first shows whether the GPU
repeats itself. For the GPU machine (the CUDA backend must be usable); nothing is appended to
RESULTS.md (a diagnosis, not a timing).

    python bench/backend_parity.py [--across 32] [--tolerance 0.01] [--seed 0] [--steps 400] [--out DIR]

The default is the 32-across DFSPH square column of the accuracy sweep (analytic walls, adaptive
steps of at most 4 ms), whose front errors differ between the backends (bench/RESULTS.md).
"""

import argparse
import os
import sys

import numpy as np

import sphcore
from sphcore import accuracy, validation

FIELDS = ("positions", "velocities", "densities", "pressures")


def arrays(sim) -> dict:
    out = {f: getattr(sim, f) for f in FIELDS}
    if sim.scene.pressure_solver == "dfsph":
        out["warm_start"] = sim._warm_start()
    return out


def differences(a: dict, b: dict) -> dict:
    """Per field that differs in any bit: (particles that differ, the first 8 of them, largest |a - b|)."""
    out = {}
    for k in a:
        x, y = np.asarray(a[k], np.float64), np.asarray(b[k], np.float64)
        bad = ~((x == y) | (np.isnan(x) & np.isnan(y)))
        if bad.any():
            rows = np.unique(np.nonzero(bad)[0])
            out[k] = (len(rows), rows[:8].tolist(), float(np.nanmax(np.abs(x - y))))
    return out


def describe(d: dict) -> str:
    return "; ".join(f"{k}: {v[0]} particles (first {v[1]}), max |diff| {v[2]:.3g}" for k, v in d.items()) or "same bits"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--across", type=int, default=32, help="particles across the column")
    ap.add_argument("--tolerance", type=float, default=0.01, help="DFSPH's density and divergence tolerance")
    ap.add_argument("--seed", type=int, default=0, help="0: the lattice start; else a jittered one (as the sweep's)")
    ap.add_argument("--steps", type=int, default=400, help="steps to compare at most")
    ap.add_argument("--out", default=os.environ.get("OUT", "parity"), help="folder for the saved states")
    args = ap.parse_args()
    if not sphcore.backends()["cuda"]["usable"]:
        print(f"the CUDA backend is not usable here: {sphcore.backends()['cuda']}")
        return 2
    os.makedirs(args.out, exist_ok=True)
    kwargs = accuracy.starting({"particles_per_width": args.across, **accuracy.dfsph_setting(args.tolerance)}, args.seed)
    scene = validation.martin_moyce_scene(**kwargs)
    cpu, gpu, again = (sphcore.Solver(scene, backend=b) for b in ("cpu", "cuda", "cuda"))
    tag = f"{args.across}across_tol{args.tolerance:g}_seed{args.seed}"
    before = os.path.join(args.out, f"before_{tag}.npz")
    print(f"{tag}: {cpu.n_particles} particles, {sphcore.backends()['cuda']}", flush=True)
    for _ in range(args.steps):
        cpu.save(before)
        for sim in (cpu, gpu, again):
            sim.step(1)
        a, b = arrays(cpu), arrays(gpu)
        repeat = differences(b, arrays(again))
        if repeat:
            print(f"step {cpu.steps}: the GPU does not repeat itself: {describe(repeat)}")
        d = differences(a, b)
        if not d and cpu.time == gpu.time and cpu.pressure_solve_stats == gpu.pressure_solve_stats:
            continue
        print(f"first difference after step {cpu.steps} (time: cpu {cpu.time!r}, gpu {gpu.time!r})")
        print(f"  solve: cpu {cpu.pressure_solve_stats}\n         gpu {gpu.pressure_solve_stats}")
        print(f"  {describe(d)}")
        replay_cpu, replay_gpu = sphcore.Solver.load(before, "cpu"), sphcore.Solver.load(before, "cuda")
        replay_cpu.step(1)
        replay_gpu.step(1)
        print(f"  replayed from the CPU's checkpoint: cpu vs cpu {describe(differences(arrays(replay_cpu), a))}; "
              f"gpu vs cpu {describe(differences(arrays(replay_gpu), a))}; "
              f"gpu vs gpu {describe(differences(arrays(replay_gpu), b))}")
        np.savez(os.path.join(args.out, f"after_{tag}.npz"), **{"cpu_" + k: v for k, v in a.items()},
                 **{"gpu_" + k: v for k, v in b.items()})
        for k in range(1, 31):
            cpu.step(1)
            gpu.step(1)
            if k % 5 == 0:
                print(f"  +{k} steps: {describe(differences(arrays(cpu), arrays(gpu)))}", flush=True)
        return 0
    print(f"no difference in {args.steps} steps (time {cpu.time})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
