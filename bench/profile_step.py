"""A fixed workload for profilers (ncu): the 1M-particle block of bench/backends.py, 40 steps.

    ncu --launch-skip 150 --launch-count 16 python bench/profile_step.py [n_particles] [backend] [steps] [seed_cube]

With seed_cube (n_particles 1000) it runs the seed's cube, the scene of bench/backends.py's 1,000 row.

The block collapses as it runs, and the step's cost changes with it: to profile a later state, give
more steps and skip to them (ncu's --launch-skip counts only the kernels its -k filter matches).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from backends import block_scene  # noqa: E402

import sphcore  # noqa: E402

n = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
if len(sys.argv) > 4 and sys.argv[4] != "seed_cube":
    sys.exit(f"profile_step.py: scene {sys.argv[4]!r}: only seed_cube, or none for the block")
scene = sphcore.load_scene("seed_cube") if len(sys.argv) > 4 else block_scene(n)
if len(sys.argv) > 4 and scene.n_particles != n:
    sys.exit(f"profile_step.py: seed_cube has {scene.n_particles} particles, not n_particles = {n}")
sim = sphcore.Solver(scene, backend=sys.argv[2] if len(sys.argv) > 2 else "cuda")
sim.step(int(sys.argv[3]) if len(sys.argv) > 3 else 40)
print(sim.stats())
