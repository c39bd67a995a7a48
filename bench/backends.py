"""CPU and CUDA side by side: the seed's table (125 and 1,000 particles, 1,000 frames of one step,
each frame a separate step(1) call as the seed's loop did), then ms/step from batched step(n) calls,
particle-steps/s, neighbours per particle and bytes per particle at larger sizes.

    python bench/backends.py [--sizes 10000,100000,1000000] [--backends cpu,cuda] [--no-append]

Each size is a resting-then-collapsing water block (spacing 0.01 m, h = 0.02 m, the seed's constants)
in a tank twice its width; timings are taken after a warm-up of 20 steps, from the same run. The
layout column is the solver's step_layout: how its step ran.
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
from sphcore import _core  # noqa: E402


def block_scene(n_target: int, precision: str = "float32") -> sphcore.Scene:
    side = max(1, round(n_target ** (1 / 3)))
    a = side * 0.01
    return sphcore.load_scene("dam_break").replace(
        name=f"block{side}", precision=precision,
        box_max=[2 * a + 0.02, a + 0.02, a + 0.01],
        block=[{"min": [0.005, 0.005, 0.005], "count": [side, side, side], "spacing": 0.01}],
    )


def neighbours_per_particle(scene: sphcore.Scene) -> float:
    x, _ = scene.initial_state()
    pairs = _core.probe_grid_pairs(sphcore.solver._config(scene), x, scene.precision)
    return 2 * len(pairs) / len(x) + 1  # + the particle itself, as the density sum counts it


def time_steps(sim: sphcore.Solver, seconds: float, min_steps: int = 3) -> tuple[float, int]:
    """Median ms/step over repeats of a batch sized to take about `seconds` in all."""
    t0 = time.perf_counter()
    sim.step(2)
    est = max((time.perf_counter() - t0) / 2, 1e-7)
    batch = max(min_steps, int(seconds / 5 / est))
    samples = []
    for _ in range(5):
        t0 = time.perf_counter()
        sim.step(batch)
        samples.append((time.perf_counter() - t0) / batch)
    return 1e3 * float(np.median(samples)), batch * 5


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1000,10000,100000,1000000,4000000",
                    help="particle counts; 1000 is the seed cube itself, the others water blocks")
    ap.add_argument("--backends", default="cpu,cuda")
    ap.add_argument("--cpu-max", type=int, default=1_000_000, help="largest size run on the CPU")
    ap.add_argument("--seconds", type=float, default=2.0, help="time budget per measurement")
    ap.add_argument("--no-append", action="store_true", help="print only; do not append to RESULTS.md")
    args = ap.parse_args(argv)
    usable = sphcore.backends()
    backends = [b for b in args.backends.split(",") if usable[b]["usable"]]
    skipped = [f"{b}: {usable[b]['why']}" for b in args.backends.split(",") if not usable[b]["usable"]]
    info = sphcore.build_info()
    devices = f"CPU: {report.cpu_name()}, {info['openmp_threads']} OpenMP threads ({info['cpu_flags']})"
    if "cuda" in backends:
        devices += f"; GPU: {_core.cuda_device_name()} ({info['cuda']})"
    if skipped:
        devices += "; not run: " + "; ".join(skipped)

    # --- the seed's table: 1,000 frames of one step each ---
    seed_rows = []
    for n_side in (5, 10):
        scene = sphcore.load_scene("seed_cube").replace(
            block=[{"min": [0.455, 0.5, 0.455], "count": [n_side] * 3, "spacing": 0.01}])
        for b in backends:
            sim = sphcore.Solver(scene, backend=b)
            sim.step(10)  # warm-up (graph capture on CUDA)
            t0 = time.perf_counter()
            for _ in range(1000):
                sim.step(1)
            total = time.perf_counter() - t0
            seed_rows.append([b, n_side**3, f"{total * 1e3 / 1000:.4f}", f"{total:.3f}"])
    seed_table = report.markdown_table(["backend", "particles", "average ms/frame", "total s (1,000 frames)"], seed_rows)

    # --- sizes ---
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        scene = sphcore.load_scene("seed_cube") if n == 1000 else block_scene(n)
        nb = neighbours_per_particle(scene) if scene.n_particles <= 1_000_000 else float("nan")
        for b in backends:
            if b == "cpu" and scene.n_particles > args.cpu_max:
                continue
            sim = sphcore.Solver(scene, backend=b)
            sim.step(20)
            ms, steps = time_steps(sim, args.seconds)
            mem = sim.memory()
            threads = info["openmp_threads"] if b == "cpu" else "-"
            rows.append([b, sim.step_layout, scene.name, threads, f"{scene.n_particles:,}", f"{ms:.4f}",
                         f"{scene.n_particles / ms * 1e3:.3e}", f"{nb:.1f}", f"{(mem['state']) / scene.n_particles:.0f}",
                         f"{(mem['sort'] + mem['grid']) / scene.n_particles:.0f}", steps])
            print(f"{b:5s} n={scene.n_particles:>9,} {ms:9.4f} ms/step ({sim.step_layout})", flush=True)
    table = report.markdown_table(
        ["backend", "layout", "scene", "threads", "particles", "ms/step", "particle-steps/s", "neighbours/particle",
         "state B/particle", "sort+grid B/particle", "steps timed"], rows)
    out = "Seed table (one step per frame):\n\n" + seed_table + "\n\nScaling:\n\n" + table
    print(devices)
    print(out)
    if not args.no_append:
        report.append_results("bench/backends.py", devices, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
