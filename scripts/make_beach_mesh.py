"""The unit wedge the built-in wave_flume's beach is made of: sphcore/scenes/meshes/beach.stl.

    python scripts/make_beach_mesh.py

A triangular prism, x and z in [0, 1], rising from y = 0 at x = 0 to y = 1 at x = 1 (its faces: the
slope, the floor y = 0, the back x = 1, the two ends z = 0 and z = 1), closed and wound outwards;
the scene scales it per axis to a beach of its slope and width (and, turned 180 degrees about z,
to the wedge of water over the beach).
"""

from pathlib import Path

import numpy as np
import trimesh

OUT = Path(__file__).resolve().parents[1] / "python" / "sphcore" / "scenes" / "meshes" / "beach.stl"


def wedge() -> trimesh.Trimesh:
    # A = (0, 0), B = (1, 0), C = (1, 1) in (x, y), at z = 0 (0, 1, 2) and z = 1 (3, 4, 5)
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1]], dtype=float)
    f = np.array([[0, 2, 1], [3, 4, 5],             # ends z = 0 (normal -z), z = 1 (+z)
                  [0, 1, 4], [0, 4, 3],             # floor (-y)
                  [1, 2, 5], [1, 5, 4],             # back (+x)
                  [0, 3, 5], [0, 5, 2]])            # slope (-x + y)
    return trimesh.Trimesh(v, f, process=False)


if __name__ == "__main__":
    mesh = wedge()
    assert mesh.is_watertight and mesh.is_winding_consistent and abs(mesh.volume - 0.5) < 1e-12
    mesh.export(OUT)
    print(f"wrote {OUT} ({len(mesh.faces)} triangles, volume {mesh.volume})")
