"""The bridge pier that the built-in scene pier_dam_break stands in the flow: a column of stadium
cross-section (a rectangle with a half-round nose at either end, the shape of a river pier that
parts the current), written as python/sphcore/scenes/meshes/pier.stl.

    python scripts/make_pier_mesh.py

In metres, y up: 0.16 m long (x, along the flow), 0.06 m wide (z), 0.3 m tall, standing on y = 0,
centred on x = z = 0 (the scene places it). Each nose is a half circle of NOSE_SEGMENTS segments;
the sides are quads of two triangles, each cap a fan round its centre: 4 x 50 = 200 triangles,
wound counter-clockwise seen from outside (checked: closed, positive volume, the area and volume of
the exact shape to the polygon's accuracy).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh

LENGTH, WIDTH, HEIGHT = 0.16, 0.06, 0.3
NOSE_SEGMENTS = 24
OUT = Path(__file__).resolve().parents[1] / "python" / "sphcore" / "scenes" / "meshes" / "pier.stl"


def outline() -> np.ndarray:
    """The cross-section's corners (x, z), counter-clockwise in (x, z): the downstream nose (x > 0)
    from -z to +z, then the upstream one back."""
    r, half = WIDTH / 2, LENGTH / 2 - WIDTH / 2
    a = np.linspace(-math.pi / 2, math.pi / 2, NOSE_SEGMENTS + 1)
    front = np.stack([half + r * np.cos(a), r * np.sin(a)], axis=1)
    return np.concatenate([front, -front])


def pier() -> trimesh.Trimesh:
    p = outline()
    k = len(p)
    bottom = np.stack([p[:, 0], np.zeros(k), p[:, 1]], axis=1)
    top = bottom + [0.0, HEIGHT, 0.0]
    vertices = np.concatenate([bottom, top, [[0.0, 0.0, 0.0], [0.0, HEIGHT, 0.0]]])
    i = np.arange(k)
    j = (i + 1) % k
    # the outline runs counter-clockwise in (x, z), i.e. about x cross z = -y: a bottom triangle
    # (centre, i, j) faces down, a top one (centre, j, i) up, and a side quad i -> j -> up faces out
    # as (i, top i, top j), (i, top j, j)
    sides = np.concatenate([np.stack([i, k + i, k + j], axis=1), np.stack([i, k + j, j], axis=1)])
    caps = np.concatenate([np.stack([np.full(k, 2 * k), i, j], axis=1), np.stack([np.full(k, 2 * k + 1), k + j, k + i], axis=1)])
    return trimesh.Trimesh(vertices, np.concatenate([sides, caps]), process=False)


def main() -> None:
    mesh = pier()
    exact_area = 2 * (math.pi * (WIDTH / 2) ** 2 + (LENGTH - WIDTH) * WIDTH)
    exact_area += HEIGHT * (math.pi * WIDTH + 2 * (LENGTH - WIDTH))
    exact_volume = HEIGHT * (math.pi * (WIDTH / 2) ** 2 + (LENGTH - WIDTH) * WIDTH)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0, "not closed and outward"
    assert abs(mesh.volume / exact_volume - 1) < 2e-3 and abs(mesh.area / exact_area - 1) < 2e-3
    OUT.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(OUT)
    print(f"{OUT}: {len(mesh.faces)} triangles, {mesh.volume:.6f} m^3 ({exact_volume:.6f} exact), "
          f"{mesh.area:.5f} m^2 ({exact_area:.5f} exact)")


if __name__ == "__main__":
    main()
