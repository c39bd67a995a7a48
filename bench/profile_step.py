"""A fixed workload for profilers (ncu): the 1M-particle block of bench/backends.py, 40 steps.

    ncu --launch-skip 150 --launch-count 16 python bench/profile_step.py [n_particles] [backend]
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from backends import block_scene  # noqa: E402

import sphcore  # noqa: E402

n = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
sim = sphcore.Solver(block_scene(n), backend=sys.argv[2] if len(sys.argv) > 2 else "cuda")
sim.step(40)
print(sim.stats())
