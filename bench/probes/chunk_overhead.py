"""What the host's checks cost small scenes' steps: us/step of batched step(n) calls with
scene.check_every (steps between the synchronising reads of the clock and the non-finite flags)
at 100 (the default), 1,000 and 10^6, on the CUDA backend; each setting twice, in alternating order.
The seed cube stands for 1,000 particles, bench/backends.py's water blocks for the other sizes.

    python bench/probes/chunk_overhead.py [--seconds 0.3] [--sizes 1000,10648]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parents[1]))
from backends import block_scene, time_steps  # noqa: E402

import sphcore  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=0.3)
    ap.add_argument("--sizes", default="1000,10648")
    args = ap.parse_args()
    settings = (100, 1000, 10**6)
    for n in (int(s) for s in args.sizes.split(",")):
        base = sphcore.load_scene("seed_cube") if n == 1000 else block_scene(n)
        for order in (settings, settings[::-1]):
            for every in order:
                sim = sphcore.Solver(base.replace(check_every=every), backend="cuda")
                sim.step(20)
                ms, steps = time_steps(sim, args.seconds)
                print(f"n={base.n_particles:>7,} check_every={every:>8,}: {ms * 1e3:8.3f} us/step ({steps} steps)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
