"""Geometry from triangle meshes (OBJ, STL, PLY, read with trimesh): a fluid volume filled on a
lattice (`[[block]] shape = "mesh"`) and a solid body sampled on its surface (`[[obstacle]] shape =
"mesh"`).

A mesh is placed by `scale` (a factor, or one per axis), then `rotation` (degrees about x, then y,
then z: R = Rz Ry Rx) and `translation` [m]. Its fluid is the lattice of the block's spacing, in
cells from the placed mesh's lower bound (points at lo + spacing (k + 1/2)), whose points lie inside
the mesh.

Inside: by the parity of a ray's crossings. Each lattice row (fixed y, z) is a ray along +x; a
triangle whose projection onto the (y, z) plane covers the row's point is crossed once, at the x of
its plane there; a point of the row is inside where an odd number of crossings lie below its x.
A row through an edge or a vertex of the projection is where parity tests go wrong; the coverage
test here is the rasteriser's "top-left" rule on each projected triangle made counter-clockwise: a
point on an edge belongs to the triangle only if the edge is a top or a left one, so the triangles
around it (which tile the projection of a closed surface twice, once from the front and once from
the back) count it once each. Edge-on triangles (zero projected area) cover nothing. Every test is
exact on the mesh's float64 coordinates up to the rounding of the edge functions. Cost: the rows
each triangle's projection spans, not points x triangles.

A body's triangles are wound consistently (`oriented`): within each connected piece by the parity
of the flips along a spanning tree of the triangles' shared edges, and for a closed mesh each piece
outwards, tested by whether a point just off its largest triangle, on the side its normal points
to, lies inside the whole mesh (for a single closed piece that is the sign of its signed volume;
the test also orients the inner shell of a hollow body towards its cavity).

A body's surface is sampled (`surface_samples`) for Akinci et al. 2012's boundary particles, which
want it evenly covered at about `spacing` apart: candidates on each triangle, the centres of cells
at most a fifth of the spacing across (rows parallel to its shortest edge, so that slivers get
points along their length), each weighted by its cell's area; a maximal Poisson-disk subset of them
(no two closer than r; every candidate within r of one), its radius r set so that the count is about
area / spacing^2 (a square lattice's); a few Lloyd iterations (each sample moved to the weighted
centroid of the candidates nearest to it, put back on the nearest triangle), which even the pattern
out; then the candidates still farther than FILL_RADIUS spacings from every sample get samples of
their own (a Poisson-disk subset of them), so that every point of the surface lies within about 0.75
spacings of a sample, at about 1.1 to 1.2 times area / spacing^2 samples (a Lloyd pattern is less
regular than a lattice; an open sheet's rim, which Lloyd's cells pull the samples away from, adds a
row). The Voronoi cells are Euclidean, so the samples see across edges and thin walls: a triangle's
edges and corners are no separate samples (none is sampled twice), and the two faces of a plate
thinner than the spacing share one layer's worth. Deterministic (no random numbers); its cost grows
with the candidates (area / spacing^2 and the triangles), not with their product.
"""

from __future__ import annotations

import functools
import math
import os

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components
from scipy.spatial import cKDTree

from .errors import SceneError

MESH_SUFFIXES = (".obj", ".stl", ".ply")
# Surface sampling (module docstring): candidates per spacing; the Lloyd iterations; the distance,
# in spacings, beyond which a candidate gets a sample of its own.
CANDIDATES_PER_SPACING = 5
LLOYD_ITERATIONS = 10
FILL_RADIUS = 0.66
# Shading normals: adjacent triangles whose normals differ by more than this are a crease.
CREASE_DEG = 30.0


def rotation_matrix(degrees) -> np.ndarray:
    """Rz Ry Rx for angles in degrees about x, then y, then z (float64 (3, 3))."""
    ax, ay, az = (math.radians(float(d)) for d in degrees)
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _trimesh():
    try:
        import trimesh
    except ImportError as e:
        raise SceneError(f"mesh geometry needs trimesh, which did not import ({e}); install it with: "
                         f"pip install trimesh") from None
    return trimesh


@functools.lru_cache(maxsize=32)
def _read(path: str, mtime_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """A mesh file's vertices (float64) and triangles (int64), cached by path and modification time."""
    trimesh = _trimesh()
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as e:  # trimesh raises what its loaders raise: name the file, not the parser
        raise SceneError(f"mesh file '{path}' could not be read: {' '.join(str(e).split()) or type(e).__name__}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SceneError(f"mesh file '{path}' holds no triangles")
    v = np.array(mesh.vertices, dtype=np.float64)
    f = np.array(mesh.faces, dtype=np.int64)
    v.flags.writeable = f.flags.writeable = False
    return v, f


def read_mesh(path: str, name: str) -> tuple[np.ndarray, np.ndarray]:
    """The vertices and triangles of the mesh file `path` (the field `name` gave it); a SceneError
    naming the field and the file where it is missing, of another kind, or unreadable."""
    if not isinstance(path, str) or not path:
        raise SceneError(f"field '{name}' must name a mesh file ({', '.join(MESH_SUFFIXES)}), got {path!r}")
    if not os.path.isfile(path):
        raise SceneError(f"field '{name}': the mesh file '{path}' does not exist")
    if not path.lower().endswith(MESH_SUFFIXES):
        raise SceneError(f"field '{name}': '{path}' is not a mesh file this reads ({', '.join(MESH_SUFFIXES)})")
    try:
        return _read(path, os.stat(path).st_mtime_ns)
    except SceneError as e:
        raise SceneError(f"field '{name}': {e}") from None


def open_edges(triangles: np.ndarray) -> int:
    """Edges that do not belong to exactly two triangles, each once either way (0: closed and
    consistently wound, the condition for an inside)."""
    e, _, undirected = _edges(np.asarray(triangles, dtype=np.int64))
    _, counts = np.unique(e[:, 0] * (int(e.max(initial=0)) + 1) + e[:, 1], return_counts=True)
    return int((np.bincount(undirected) != 2).sum() + (counts != 1).sum())


def _edges(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each triangle's three directed edges (corner k to k + 1), as (3 T, 2) vertex pairs, the
    triangle of each, and each edge's undirected id (0, 1, ... over the distinct vertex pairs)."""
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    owner = np.tile(np.arange(len(triangles)), 3)
    key = e.min(axis=1) * (int(e.max(initial=0)) + 1) + e.max(axis=1)
    _, ids = np.unique(key, return_inverse=True)
    return e, owner, ids.reshape(-1)


def placed(vertices, scale, rotation, translation) -> np.ndarray:
    """The vertices scaled (per axis), rotated (rotation_matrix) and translated, float64."""
    return (np.asarray(vertices, dtype=np.float64) * np.asarray(scale, dtype=np.float64)) @ rotation_matrix(rotation).T \
        + np.asarray(translation, dtype=np.float64)


def inside(points, vertices, triangles) -> np.ndarray:
    """Whether each point lies inside the closed mesh, by the parity of the crossings of a ray along
    +x (module docstring). Points (n, 3) float64; a bool array (n,)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, dtype=bool)
    t = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles)]  # (T, 3 corners, xyz)
    # the rows: the points' distinct (y, z)
    rows, point_row = np.unique(p[:, 1:], axis=0, return_inverse=True)  # sorted by y, then z
    point_row = point_row.reshape(-1)
    ys, zs = rows[:, 0], rows[:, 1]
    # projected triangles, made counter-clockwise in (y, z)
    a, b, c = t[:, 0, 1:], t[:, 1, 1:], t[:, 2, 1:]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    keep = area != 0
    t, a, b, c, area = t[keep], a[keep], b[keep], c[keep], area[keep]
    flip = area < 0
    b, c = np.where(flip[:, None], c, b), np.where(flip[:, None], b, c)
    tb, tc = np.where(flip[:, None], t[:, 2], t[:, 1]), np.where(flip[:, None], t[:, 1], t[:, 2])
    ta = t[:, 0]
    # candidate (triangle, row) pairs: the rows within each projection's bounding box
    lo_y = np.minimum(np.minimum(a[:, 0], b[:, 0]), c[:, 0])
    hi_y = np.maximum(np.maximum(a[:, 0], b[:, 0]), c[:, 0])
    lo_z = np.minimum(np.minimum(a[:, 1], b[:, 1]), c[:, 1])
    hi_z = np.maximum(np.maximum(a[:, 1], b[:, 1]), c[:, 1])
    first = np.searchsorted(ys, lo_y, side="left")
    last = np.searchsorted(ys, hi_y, side="right")
    span = last - first
    tri = np.repeat(np.arange(len(a)), span)
    cand = np.arange(span.sum()) - np.repeat(np.cumsum(span) - span, span) + np.repeat(first, span)
    in_z = (zs[cand] >= lo_z[tri]) & (zs[cand] <= hi_z[tri])
    tri, cand = tri[in_z], cand[in_z]
    q = np.stack([ys[cand], zs[cand]], axis=1)
    covered = np.ones(len(tri), dtype=bool)
    for u, w in ((a, b), (b, c), (c, a)):  # each edge u -> w, the triangle on its left
        u, w = u[tri], w[tri]
        e = (w[:, 0] - u[:, 0]) * (q[:, 1] - u[:, 1]) - (w[:, 1] - u[:, 1]) * (q[:, 0] - u[:, 0])
        dy, dz = w[:, 0] - u[:, 0], w[:, 1] - u[:, 1]
        # top-left rule for a counter-clockwise triangle in (y, z): a "top" edge runs along -y
        # (horizontal, dz = 0, dy < 0), a "left" edge downwards (dz < 0)
        top_left = (dz < 0) | ((dz == 0) & (dy < 0))
        covered &= (e > 0) | ((e == 0) & top_left)
    tri, cand, q = tri[covered], cand[covered], q[covered]
    # the crossing's x: the triangle's plane at (y, z)
    pa, pb, pc = ta[tri], tb[tri], tc[tri]
    n = np.cross(pb - pa, pc - pa)
    x_cross = pa[:, 0] - (n[:, 1] * (q[:, 0] - pa[:, 1]) + n[:, 2] * (q[:, 1] - pa[:, 2])) / n[:, 0]
    # per row, the crossings below each point's x: parity. One sorted key for both, the row's
    # index plus x mapped into [0, 1/2]: the search stays within the point's own row.
    x_lo = min(float(p[:, 0].min()), float(x_cross.min(initial=np.inf)))
    x_span = max(float(p[:, 0].max()), float(x_cross.max(initial=-np.inf))) - x_lo + 1.0
    crossing_key = np.sort(cand + 0.5 * (x_cross - x_lo) / x_span)
    point_key = point_row + 0.5 * (p[:, 0] - x_lo) / x_span
    below = np.searchsorted(crossing_key, point_key, side="left") - np.searchsorted(crossing_key, point_row, side="left")
    return below % 2 == 1


def fill(vertices, triangles, spacing: float) -> np.ndarray:
    """The lattice points of `spacing` inside the closed mesh (float64 (n, 3), x fastest), in cells
    from its lower bound: lo + spacing (k + 1/2)."""
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    counts = np.ceil((hi - lo) / spacing - 1e-9).astype(np.int64)  # cells covering the bounds
    if counts.min() <= 0:
        return np.zeros((0, 3))
    axes = [lo[k] + spacing * (np.arange(counts[k]) + 0.5) for k in range(3)]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    points = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    return points[inside(points, v, triangles)]


def mesh_block_lattice(path: str, scale, rotation, translation, spacing: float, name: str) -> np.ndarray:
    """A mesh block's particles: its file read (read_mesh), checked closed, placed and filled; a
    SceneError naming the field and the file where the mesh is open or holds no lattice point."""
    return _mesh_block_lattice(path, os.stat(path).st_mtime_ns if os.path.isfile(path) else 0,
                               tuple(scale), tuple(rotation), tuple(translation), float(spacing), name)


@functools.lru_cache(maxsize=32)
def _mesh_block_lattice(path, mtime_ns, scale, rotation, translation, spacing, name) -> np.ndarray:
    v, f = read_mesh(path, name)
    bad = open_edges(f)
    if bad:
        raise SceneError(f"field '{name}': the mesh '{path}' is not closed (not watertight, or its triangles are "
                         f"not wound consistently): {bad} of its edges do not join exactly two triangles, so "
                         f"it has no inside to fill; close it (e.g. Blender's 3D-Print Toolbox) or fill another shape")
    x = fill(placed(v, scale, rotation, translation), f, spacing)
    if len(x) == 0:
        size = np.ptp(placed(v, scale, rotation, translation), axis=0)
        raise SceneError(f"field '{name}': the mesh '{path}', placed ({size.round(6).tolist()} m across), holds no "
                         f"point of a lattice of spacing {spacing:g} m; use a spacing below {size.min() / 2:.3g} m "
                         f"or a larger scale")
    x.flags.writeable = False
    return x


# ---------------------------------------------------------------------------------------------
# Solid bodies: orientation, surface samples, shading normals


def oriented(vertices, triangles) -> tuple[np.ndarray, bool]:
    """The triangles wound consistently (counter-clockwise seen from outside for a closed mesh),
    and whether the mesh is closed (module docstring). A piece that cannot be wound consistently
    (non-orientable, or with edges of three or more triangles) is left as it is and counts as open."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.array(triangles, dtype=np.int64)
    t = len(f)
    e, owner, ids = _edges(f)
    order = np.argsort(ids, kind="stable")
    per_edge = np.bincount(ids)
    # the edges of exactly two triangles: the adjacency; parity 1 where both run the same way (one
    # of the two must flip)
    first = np.cumsum(per_edge) - per_edge
    pair = per_edge == 2
    i, j = order[first[pair]], order[first[pair] + 1]
    same = (e[i, 0] == e[j, 0]).astype(np.int8)
    # a spanning forest: breadth first from a virtual root joined to the first triangle of each
    # piece (connected component). A triangle's flip is the parity summed (mod 2) along its path to
    # that triangle, by pointer jumping (each round doubles the hops: log2 of the depth rounds)
    ti, tj = np.concatenate([owner[i], owner[j]]), np.concatenate([owner[j], owner[i]])
    adjacency = coo_matrix((np.ones(len(ti), np.int8), (ti, tj)), shape=(t, t)).tocsr()
    _, label = connected_components(adjacency, directed=False)
    _, firsts = np.unique(label, return_index=True)
    graph = coo_matrix((np.ones(len(ti) + len(firsts), np.int8),
                        (np.concatenate([ti, np.full(len(firsts), t)]), np.concatenate([tj, firsts]))),
                       shape=(t + 1, t + 1)).tocsr()
    _, parent = breadth_first_order(graph, t, directed=True, return_predecessors=True)
    parent = parent[:t]
    parent = np.where(parent == t, np.arange(t), parent)  # a piece's first triangle: its own parent
    pair_key = ti * t + tj
    by_key = np.argsort(pair_key)
    at = by_key[np.clip(np.searchsorted(pair_key, np.arange(t) * t + parent, sorter=by_key), 0, max(len(by_key) - 1, 0))] \
        if len(by_key) else np.zeros(t, dtype=np.int64)
    flip = np.where(parent == np.arange(t), 0, np.concatenate([same, same, [0]])[at]).astype(np.int8)
    hop = parent
    while np.any(hop != hop[hop]):
        flip, hop = flip ^ flip[hop], hop[hop]
    piece = hop
    f = np.where(flip[:, None] == 1, f[:, ::-1], f)
    if open_edges(f):
        return f, False
    # closed: each piece outwards. A point just off the piece's largest triangle, along its normal,
    # lies outside the body where the normal points out
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    area = np.linalg.norm(n, axis=1)
    by_piece = np.lexsort((-area, piece))  # each piece's triangles, the largest first
    roots, first_of = np.unique(piece[by_piece], return_index=True)
    largest = by_piece[first_of]
    size = float(np.linalg.norm(np.ptp(v, axis=0)))
    probe = v[f[largest]].mean(axis=1) + 1e-6 * size * n[largest] / np.maximum(area[largest, None], 1e-300)
    inward = roots[inside(probe, v, f)]
    return np.where(np.isin(piece, inward)[:, None], f[:, ::-1], f), True


def _candidates(t: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points on the triangles t (T, 3, 3) at most about `delta` from every point of them, their
    weights (areas; they sum to each triangle's) and triangles. Each triangle is swept from its
    shortest edge a -> b to the opposite corner c: p(s, u) = (1 - u) (a + s (c - a)) + u (b + s (c - b)),
    |dp/du x dp/ds| = 2 A (1 - s); m = ceil(longest edge / delta) rows s = (j + 1/2) / m, each with
    n = ceil(row length / delta) points u = (i + 1/2) / n, the centres of cells at most delta across
    (|dp/du| <= |b - a|, |dp/ds| <= the longest edge), weighted by the midpoint rule (exact for the
    linear 1 - s). A triangle smaller than delta gets one point; a sliver one row of them along it."""
    lengths = np.linalg.norm(t[:, [1, 2, 0]] - t, axis=2)  # edge k: corner k to k + 1
    k = lengths.argmin(axis=1)
    idx = np.arange(len(t))
    a, b, c = t[idx, k], t[idx, (k + 1) % 3], t[idx, (k + 2) % 3]
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    m = np.maximum(1, np.ceil(lengths.max(axis=1) / delta - 1e-9)).astype(np.int64)
    tri = np.repeat(idx, m)
    s = (np.arange(len(tri)) - np.repeat(np.cumsum(m) - m, m) + 0.5) / m[tri]
    n = np.maximum(1, np.ceil(lengths[idx, k][tri] * (1 - s) / delta - 1e-9)).astype(np.int64)
    row = np.repeat(np.arange(len(tri)), n)
    u = (np.arange(len(row)) - np.repeat(np.cumsum(n) - n, n) + 0.5) / n[row]
    tr, sr = tri[row], s[row][:, None]
    p0 = a[tr] + sr * (c[tr] - a[tr])
    x = p0 + u[:, None] * (b[tr] + sr * (c[tr] - b[tr]) - p0)
    return x, area2[tr] * (1 - sr[:, 0]) / m[tr] / n[row], tr


def _poisson_disk(x: np.ndarray, tree: cKDTree, r: float, alive: np.ndarray) -> np.ndarray:
    """A maximal subset of the candidates x[alive] no two of which are closer than r (every one of
    them within r of the subset), in candidate order within each cell, in rounds of the eight
    parities of a grid of cells r wide: the first live candidate of each cell of one parity is
    taken at once (two cells of one parity lie a cell apart, so those are r apart), and every
    candidate within r of one is retired. Indices into x, sorted."""
    cell = np.floor((x - x.min(axis=0)) / r).astype(np.int64)
    dims = cell.max(axis=0) + 1
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    parity = (cell[:, 0] & 1) + 2 * (cell[:, 1] & 1) + 4 * (cell[:, 2] & 1)
    alive = alive.copy()
    chosen = []
    while alive.any():
        for p in range(8):
            live = np.flatnonzero(alive & (parity == p))
            if len(live) == 0:
                continue
            _, first = np.unique(key[live], return_index=True)
            pick = live[first]
            chosen.append(pick)
            near = tree.query_ball_point(x[pick], r, return_sorted=False)
            alive[np.concatenate([np.asarray(q, dtype=np.int64) for q in near])] = False
    return np.sort(np.concatenate(chosen)) if chosen else np.zeros(0, dtype=np.int64)


def _closest_on_triangles(p, a, b, c) -> np.ndarray:
    """The point of each triangle (a, b, c) nearest to p, all (n, 3): Ericson, Real-Time Collision
    Detection (2005), 5.1.5, by the region of the triangle's plane that p projects into."""
    ab, ac = b - a, c - a
    d1, d2 = np.einsum("ij,ij->i", ab, p - a), np.einsum("ij,ij->i", ac, p - a)
    d3, d4 = np.einsum("ij,ij->i", ab, p - b), np.einsum("ij,ij->i", ac, p - b)
    d5, d6 = np.einsum("ij,ij->i", ab, p - c), np.einsum("ij,ij->i", ac, p - c)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        cases = [  # (region, point): the first region that holds decides
            ((d1 <= 0) & (d2 <= 0), a),
            ((d3 >= 0) & (d4 <= d3), b),
            ((d6 >= 0) & (d5 <= d6), c),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + (d1 / (d1 - d3))[:, None] * ab),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + (d2 / (d2 - d6))[:, None] * ac),
            ((va <= 0) & (d4 >= d3) & (d5 >= d6), b + ((d4 - d3) / ((d4 - d3) + (d5 - d6)))[:, None] * (c - b)),
        ]
        out = a + (vb / den)[:, None] * ab + (vc / den)[:, None] * ac  # inside: its projection
    for region, point in reversed(cases):
        out = np.where(region[:, None], point, out)
    return out


def surface_samples(vertices, triangles, spacing: float) -> np.ndarray:
    """Points on the mesh's surface about `spacing` apart, evenly (module docstring): float64 (n, 3)."""
    t = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles)]
    x, w, tri = _candidates(t, spacing / CANDIDATES_PER_SPACING)
    tree = cKDTree(x)
    everywhere = np.ones(len(x), dtype=bool)
    # the disk radius: a first guess's count, scaled to area / spacing^2 (a count goes as 1 / r^2)
    target = max(1.0, w.sum() / spacing**2)
    r = 0.85 * spacing
    r *= math.sqrt(len(_poisson_disk(x, tree, r, everywhere)) / target)
    samples = x[_poisson_disk(x, tree, r, everywhere)]
    for _ in range(LLOYD_ITERATIONS):
        _, owner = cKDTree(samples).query(x, workers=-1)
        mass = np.bincount(owner, w, len(samples))
        centre = np.stack([np.bincount(owner, w * x[:, k], len(samples)) for k in range(3)], axis=1)
        moved = mass > 0
        centre[moved] /= mass[moved, None]
        centre[~moved] = samples[~moved]
        _, nearest = tree.query(centre)
        on = t[tri[nearest]]
        samples = _closest_on_triangles(centre, on[:, 0], on[:, 1], on[:, 2])
    far = cKDTree(samples).query(x, workers=-1)[0] > FILL_RADIUS * spacing
    return np.concatenate([samples, x[_poisson_disk(x, tree, FILL_RADIUS * spacing, far)]])


def shading_normals(vertices, triangles, crease_deg: float = CREASE_DEG) -> np.ndarray:
    """Each triangle corner's normal for smooth shading, (3 T, 3) float64 in the triangles' corner
    order: the area-weighted mean of the normals of the triangles at that vertex that turn by at
    most crease_deg from its own triangle's (smooth where the mesh is smooth, flat across creases)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(triangles, dtype=np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # |n| = twice the area
    unit = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    corner_vertex = f.reshape(-1)
    corner_tri = np.repeat(np.arange(len(f)), 3)
    order = np.argsort(corner_vertex, kind="stable")
    count = np.bincount(corner_vertex, minlength=len(v))
    start = np.cumsum(count) - count
    # every pair (corner, corner of the same vertex): sum_k count_k^2 pairs
    c = order  # corners grouped by vertex
    group = count[corner_vertex[c]]
    mine = np.repeat(c, group)
    offset = np.arange(len(mine)) - np.repeat(np.cumsum(group) - group, group)
    theirs = order[start[corner_vertex[mine]] + offset]
    keep = np.einsum("ij,ij->i", unit[corner_tri[mine]], unit[corner_tri[theirs]]) >= math.cos(math.radians(crease_deg))
    total = np.zeros((len(corner_vertex), 3))
    np.add.at(total, mine[keep], n[corner_tri[theirs[keep]]])
    length = np.linalg.norm(total, axis=1, keepdims=True)
    return np.where(length > 0, total / np.maximum(length, 1e-300), unit[corner_tri])


def mesh_body(path: str, scale, rotation, translation, name: str) -> tuple[np.ndarray, np.ndarray, bool]:
    """A mesh body's placed vertices (float64), its triangles wound consistently (outwards where
    closed: `oriented`) and whether it is closed; the file read by read_mesh (a SceneError naming
    `name` and the file where it is missing or unreadable), cached by path and modification time."""
    return _mesh_body(path, os.stat(path).st_mtime_ns if os.path.isfile(path) else 0,
                      tuple(scale), tuple(rotation), tuple(translation), name)


@functools.lru_cache(maxsize=64)
def _mesh_body(path, mtime_ns, scale, rotation, translation, name):
    v, f = read_mesh(path, name)
    v = placed(v, scale, rotation, translation)
    f, closed = oriented(v, f)
    v.flags.writeable = f.flags.writeable = False
    return v, f, closed


def mesh_body_samples(path: str, scale, rotation, translation, spacing: float, name: str) -> np.ndarray:
    """surface_samples of mesh_body's triangles at `spacing`, cached likewise (read-only)."""
    return _mesh_body_samples(path, os.stat(path).st_mtime_ns if os.path.isfile(path) else 0,
                              tuple(scale), tuple(rotation), tuple(translation), float(spacing), name)


@functools.lru_cache(maxsize=64)
def _mesh_body_samples(path, mtime_ns, scale, rotation, translation, spacing, name):
    v, f, _ = _mesh_body(path, mtime_ns, scale, rotation, translation, name)
    x = surface_samples(v, f, spacing)
    x.flags.writeable = False
    return x
