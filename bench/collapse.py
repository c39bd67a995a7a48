"""The step's cost along the collapse of bench/backends.py's water block: ms/step in successive
windows of steps on one Solver, from the start. The block rests, then collapses into its tank, and
the pair kernels' work grows as the disorder spreads the neighbour counts over a warp's lanes
(bench/NOTES.md, "The 83 us outside the kernels"): backends.py's ms/step is the mean of its own
window (steps 22 to ~660 at 1M on the H100), and this script says what the other windows cost.

    python bench/collapse.py [--backend cuda] [--size 1000000] [--windows 12] [--window-steps 160]
                             [--no-append]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import report  # noqa: E402
from backends import block_scene  # noqa: E402

import sphcore  # noqa: E402


def positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backend", default="cuda", choices=("cpu", "cuda"))
    ap.add_argument("--size", type=positive, default=1_000_000, help="particles (a cube of them)")
    ap.add_argument("--windows", type=positive, default=12, help="windows timed one after another")
    ap.add_argument("--window-steps", type=positive, default=160,
                    help="steps a window (a multiple of 16: whole graphs on CUDA)")
    ap.add_argument("--warm-up", type=int, default=20, help="steps before the first window")
    ap.add_argument("--no-append", action="store_true", help="print only; do not append to RESULTS.md")
    args = ap.parse_args(argv)
    if args.warm_up < 0:
        ap.error(f"--warm-up must be at least 0, not {args.warm_up}")
    usable = sphcore.backends()[args.backend]
    if not usable["usable"]:
        print(f"{args.backend} cannot run here: {usable['why']}", file=sys.stderr)
        return 2

    scene = block_scene(args.size)
    sim = sphcore.Solver(scene, backend=args.backend)
    sim.step(args.warm_up)
    rows = []
    first = args.warm_up
    for _ in range(args.windows):
        t0 = time.perf_counter()
        sim.step(args.window_steps)
        ms = 1e3 * (time.perf_counter() - t0) / args.window_steps
        last = first + args.window_steps - 1
        rows.append([f"{first:,}-{last:,}", f"{sim.time:.4f}", f"{ms:.4f}", f"{scene.n_particles / ms * 1e3:.3e}"])
        print(f"steps {first:>7,}-{last:>7,}: {ms:.4f} ms/step", flush=True)
        first = last + 1
    device = report.device_name(args.backend)
    table = report.markdown_table(["steps", "simulated time at the end (s)", "ms/step", "particle-steps/s"], rows)
    print(device)
    print(table)
    if not args.no_append:
        report.append_results(f"The step along the collapse (bench/collapse.py, {scene.n_particles:,} particles, "
                              f"{args.backend})", device, table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
