"""Martin & Moyce's column released by a gate that lifts at a finite speed (issue 7: is the early
collapse's lead over the measurements the release?). The column is settled behind a gate of
boundary particles (an obstacle box at x = a .. a + 3 spacings, the full height; velocities zeroed
every 5 ms for 0.2 s: validation.damp_to_rest, as settle_behind_gate does behind its cut box),
then the gate's bottom rises at --speeds m/s: the solver is remade every 0.5 ms with the gate
moved (a static obstacle each interval: the fluid sees a gate that steps up, not one that moves),
until the gate clears 1.2 a. Speed 0: the gate removed at once. Errors as the accuracy study's
(validation.martin_moyce_errors), three starts (the lattice, two jittered by 5%) per speed.

    python bench/gate_release.py [--across 24] [--speeds 0,100,4,2,1] [--no-append]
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
from sphcore import validation as V  # noqa: E402

A = V.MARTIN_MOYCE_A
GATE_STEP = 5e-4  # s between the gate's moves


def gated(scene: sphcore.Scene, bottom: float) -> sphcore.Scene:
    """The scene with the gate's bottom at `bottom` [m] (the scene itself once the gate is clear)."""
    if bottom >= 1.2 * A:
        return scene
    s = float(scene.blocks[0].spacing)
    gate = dict(shape="box", min=[A, bottom, 0.0], max=[A + 3 * s, 2 * A - s, scene.box_max[2]])
    return scene.replace(effects=list(scene.effects) + ["obstacles"], obstacle=[gate])


def run(across: int, speed: float, seed: int, backend: str = "cpu", t_max: float = 3.2, samples: int = 65) -> dict:
    scene = V.martin_moyce_scene(across, wall_boundary="analytic", **({"jitter": 0.05, "seed": seed} if seed else {}))
    s = float(scene.blocks[0].spacing)
    sim = sphcore.Solver(gated(scene, 0.0), backend=backend)
    V.damp_to_rest(sim)
    times = np.linspace(0.0, t_max / math.sqrt(9.81 / A), samples)
    x, v, t = sim.positions, sim.velocities, 0.0
    fronts, heights = [V.surge_front(x, s)], [V.residual_height(x, s)]
    start = time.perf_counter()
    free = None  # the solver once the gate is clear: one from there on
    for target in times[1:]:
        while t < target - 1e-12:
            now = gated(scene, speed * t if speed > 0 else math.inf)
            if now is scene:
                free = free or sphcore.Solver(scene, backend=backend, positions=x, velocities=v)
                free.advance(target - t)
                x, t = free.positions, target
                continue
            sim = sphcore.Solver(now, backend=backend, positions=x, velocities=v)
            dt = min(GATE_STEP, target - t)
            sim.advance(dt)
            x, v, t = sim.positions, sim.velocities, t + dt
        fronts.append(V.surge_front(x, s))
        heights.append(V.residual_height(x, s))
    return {**V.martin_moyce_errors(times, fronts, heights), "wall_s": time.perf_counter() - start}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--across", type=int, default=24, help="particles across the column")
    ap.add_argument("--speeds", default="0,100,4,2,1", help="the gate's lifting speeds [m/s]; 0: removed at once")
    ap.add_argument("--backend", default="cpu")
    ap.add_argument("--no-append", action="store_true", help="print only; do not append to RESULTS.md")
    args = ap.parse_args(argv)
    rows = []
    for speed in (float(v) for v in args.speeds.split(",")):
        if not (speed >= 0 and math.isfinite(speed)):
            raise SystemExit(f"--speeds: each speed must be finite and >= 0, got {speed!r}")
        runs = [run(args.across, speed, seed, args.backend) for seed in range(3)]
        err = [r["front_error_shifted"] for r in runs]
        lift = f"{A / speed * math.sqrt(9.81 / A):.3f}" if speed > 0 else "0"
        rows.append([f"{speed:g}", lift, f"{np.mean(err):.4f} +- {np.std(err):.4f}",
                     f"{np.mean([r['shift'] for r in runs]):+.3f}", f"{np.mean([r['front_error'] for r in runs]):.3f}",
                     f"{np.mean([r['height_error'] for r in runs]):.3f}", f"{np.mean([r['wall_s'] for r in runs]):.1f}"])
        print(rows[-1], flush=True)
    table = report.markdown_table(["gate speed (m/s)", "gate clear of the column at T", "front error after the shift (a)",
                                   "shift (T)", "front error unshifted (a)", "residual height error (a)",
                                   "wall s a run"], rows)
    print(table)
    if not args.no_append:
        report.append_results("Martin & Moyce released by a lifting gate (bench/gate_release.py)",
                              f"CPU: {report.cpu_name()}", table,
                              notes=f"{args.across} across, analytic walls, the gate a box of boundary particles; "
                                    "three starts a speed.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
