"""The neighbour grid (cell size h) against brute force: probe_grid_pairs must return exactly the
pairs i < j with |x_i - x_j| < h, whatever the point set: random, on cell borders, within a few
ulps of cell borders, all in one cell, on the box faces, and outside the box with walls off.

The core converts positions to the solver's precision and tests r^2 < Real(h*h) in that
precision. The reference here does the same conversion and decides each pair exactly (in float64
from float32 coordinates; from float64 ones to ~1e-16, far inside the band below). A pair whose
r^2 lies within a few ulps of h^2 can go either way with the core's rounding of r^2 (fused
multiply-adds), so such a pair may be reported or not, unless it is axis-aligned (two components
of the difference exactly 0), where r^2 = round(d * d) leaves no freedom and the answer is exact.

Cell borders: the issue's "multiples of h from box_min", and, where the core makes its cells a
little larger than h (_core.CELL_OVERSIZE), the multiples of its actual cell edge as well."""

import math

import numpy as np
import pytest

import sphcore
from sphcore import _core

PRECISIONS = ["float64", "float32"]
DTYPE = {"float64": np.float64, "float32": np.float32}
WIDE = {"float64": np.float64, "float32": np.float64}
BAND = {"float64": 1e-13, "float32": 2e-6}  # relative half-width of the "either way" band of r^2


def make_cfg(box_min, box_max, h, walls=True):
    scene = sphcore.load_scene("seed_cube").replace(
        box_min=list(box_min), box_max=list(box_max), smoothing_radius=h, walls=walls,
        block=[dict(min=list(box_min), count=[1, 1, 1], spacing=h)])
    return sphcore.solver._config(scene)


SEED_CFG = dict(box_min=(0.4, 0.4, 0.4), box_max=(0.6, 0.7, 0.6), h=0.02)  # seed_cube's grid
ODD_CFG = dict(box_min=(-1.0, -0.7, 0.3), box_max=(1.0, 0.5, 1.3), h=0.03)  # negative origin, odd h


def reference_pairs(x, h, precision):
    """(required, allowed): sets of pairs (i, j), i < j, for points x (float64 (n, 3))."""
    dt, wide = DTYPE[precision], WIDE[precision]
    xp = np.asarray(x, dtype=np.float64).astype(dt)
    xw = xp.astype(wide)
    h2 = dt(h * h)  # the core's squared radius: Real(h * h)
    h2w = wide(h2)
    required, allowed = set(), set()
    n = len(xp)
    for s in range(0, n, 256):
        d = xw[s:s + 256, None, :] - xw[None, :, :]
        r2 = np.einsum("ijk,ijk->ij", d, d)  # exact enough: far below the band
        ii, jj = np.nonzero(r2 < h2w * (1 + 4 * BAND[precision]))
        ii = ii + s
        keep = ii < jj
        ii, jj = ii[keep], jj[keep]
        r2c = r2[ii - s, jj]
        dp = xp[ii] - xp[jj]  # the core's difference, in its precision
        axis = (dp == 0).sum(axis=1) >= 2
        r2p = (dp * dp).sum(axis=1)  # exact for axis-aligned pairs (one non-zero term)
        sure_in = r2c < h2w * (1 - BAND[precision])
        band = ~sure_in & (r2c <= h2w * (1 + BAND[precision]))
        req = sure_in | (axis & (r2p < h2))
        alw = req | (band & ~axis)
        required.update(zip(ii[req].tolist(), jj[req].tolist()))
        allowed.update(zip(ii[alw].tolist(), jj[alw].tolist()))
    return required, allowed


# The full 27-cell search and, where the core offers it, the pruned rows of the CUDA kernels.
SEARCHES = [False] + (["pruned"] if "pruned" in (_core.probe_grid_pairs.__doc__ or "") else [])


@pytest.fixture(params=SEARCHES, ids=lambda m: "pruned" if m else "full")
def search(request):
    return request.param


def grid_pairs(cfg, x, precision, search=False):
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = (_core.probe_grid_pairs(cfg, x, precision, pruned=True) if search
           else _core.probe_grid_pairs(cfg, x, precision))
    out = np.asarray(out)
    assert out.dtype == np.uint32
    assert out.ndim == 2 and out.shape[1] == 2
    assert np.all(out[:, 0] < out[:, 1]), "pairs must have i < j"
    got = set(map(tuple, out.tolist()))
    assert len(got) == len(out), "a pair was reported twice"
    return got


def check(cfg, x, precision, h, min_pairs=1, search=False):
    required, allowed = reference_pairs(x, h, precision)
    got = grid_pairs(cfg, x, precision, search)
    missing = sorted(required - got)
    extra = sorted(got - allowed)
    xp = np.asarray(x, dtype=np.float64).astype(DTYPE[precision]).astype(np.float64)
    def show(pairs):
        return [(i, j, xp[i].tolist(), xp[j].tolist(), float(np.linalg.norm(xp[i] - xp[j]) / h))
                for i, j in pairs[:3]]
    assert not missing, f"{len(missing)} pairs within h missed by the grid, e.g. (i, j, xi, xj, r/h): {show(missing)}"
    assert not extra, f"{len(extra)} pairs reported that are not within h, e.g. {show(extra)}"
    assert len(required) >= min_pairs  # the case really has pairs to find
    # the "either way" band is a sliver: the check is exact for all but a handful of pairs
    assert len(allowed) - len(required) <= max(3, len(required) // 1000)
    return got


def cfg_of(c, walls=True):
    return make_cfg(c["box_min"], c["box_max"], c["h"], walls)


def uniform(rng, lo, hi, n):
    return rng.uniform(lo, hi, size=(n, 3))


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("seed", [0, 1])
def test_random_sets(precision, seed, search):
    rng = np.random.default_rng(seed)
    for c, n in ((SEED_CFG, 1500), (ODD_CFG, 2000)):
        x = uniform(rng, np.array(c["box_min"]), np.array(c["box_max"]), n)
        check(cfg_of(c), x, precision, c["h"], min_pairs=20, search=search)
    # dense: many pairs per particle (as in a liquid at rest, ~60 neighbours)
    c = SEED_CFG
    x = uniform(rng, np.array([0.45, 0.5, 0.45]), np.array([0.55, 0.6, 0.55]), 1500)
    got = check(cfg_of(c), x, precision, c["h"], min_pairs=15000, search=search)
    assert len(got) > 15000


# multiples of h, and of the core's cell edge if that differs from h
EDGES = sorted({1.0, float(getattr(_core, "CELL_OVERSIZE", 1.0))})


def border_values(lo, hi, h, precision, step):
    """lo + k * step for k = 0.. up to hi (cell borders when step is the cell edge)."""
    k = np.arange(0, int(math.floor((hi - lo) / step + 1e-9)) + 1)
    return lo + k * step


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("c", [SEED_CFG, ODD_CFG], ids=["seed", "odd"])
def test_points_on_cell_borders(precision, c, search):
    h = c["h"]
    lo, hi = np.array(c["box_min"]), np.array(c["box_max"])
    cfg = cfg_of(c)
    # lattices of spacing h and h/2 anchored at box_min: every point is on a border (in x, y
    # and z), neighbours at exactly h (not pairs: the test is strict) and h/2 (pairs); and the
    # same on the core's cell borders if its cell edge is not h
    for step in sorted({h, 0.5 * h} | {e * h for e in EDGES}):
        axes = [border_values(lo[a], hi[a], h, precision, step) for a in range(3)]
        # keep the sets small (brute force is O(N^2)): the first 8 and the last 4 planes per axis,
        # so that both faces and the interior borders next to them are covered
        axes = [np.concatenate([ax[:8], ax[-4:]]) for ax in axes]
        # and a row along x through all border planes of that axis
        row = np.tile(lo + 2 * h, (len(border_values(lo[0], hi[0], h, precision, step)), 1))
        row[:, 0] = border_values(lo[0], hi[0], h, precision, step)
        x = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        x = np.concatenate([x, row])
        check(cfg, x, precision, h, min_pairs=0 if step >= h else 100, search=search)
    # points at borders and a relative 1e-9 h either side
    for e in EDGES:
        base = np.stack(np.meshgrid(*[border_values(lo[a], hi[a], h, precision, e * h)[:6] for a in range(3)],
                                    indexing="ij"), axis=-1).reshape(-1, 3)
        x = np.concatenate([base, base + 1e-9 * h, base - 1e-9 * h])
        check(cfg, x, precision, h, min_pairs=100, search=search)


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("c", [SEED_CFG, ODD_CFG], ids=["seed", "odd"])
def test_points_within_ulps_of_cell_borders(precision, c, search):
    # On a line along each axis: for every cell border lo + k h, the 25 representable values
    # nearest to it. Pairs across two borders are at h +- a few ulps: those at less than h (in
    # the solver's own arithmetic, which here has no freedom: the pairs are axis-aligned) must be
    # found although they lie in cells two apart by a rounding of the cell index.
    h, dt = c["h"], DTYPE[precision]
    lo, hi = np.array(c["box_min"]), np.array(c["box_max"])
    cfg = cfg_of(c)
    for axis, e in [(a, e) for a in range(3) for e in EDGES]:
        vals = []
        for b in border_values(lo[axis], hi[axis], h, precision, e * h):
            v = dt(b)
            below = [v]
            above = [v]
            for _ in range(12):
                below.append(np.nextafter(below[-1], dt(-np.inf)))
                above.append(np.nextafter(above[-1], dt(np.inf)))
            vals.extend(below[::-1] + above[1:])
        vals = np.array(vals, dtype=np.float64)
        vals = vals[(vals >= lo[axis]) & (vals <= hi[axis])]
        x = np.tile(0.5 * (lo + hi), (len(vals), 1))
        x[:, axis] = vals
        check(cfg, x, precision, h, min_pairs=100, search=search)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_all_points_in_one_cell(precision, search):
    c = SEED_CFG
    h = c["h"]
    rng = np.random.default_rng(5)
    corner = np.array(c["box_min"]) + 3 * h
    x = corner + rng.uniform(0.0, h, size=(300, 3)) * (1 - 1e-6)
    got = check(cfg_of(c), x, precision, h, min_pairs=1000, search=search)
    # the cell's diagonal is sqrt(3) h: most but not all pairs are within h
    assert 0.3 * 300 * 299 / 2 < len(got) < 300 * 299 / 2


@pytest.mark.parametrize("precision", PRECISIONS)
def test_single_point_and_coincident_points(precision, search):
    c = SEED_CFG
    cfg = cfg_of(c)
    x = np.array([[0.5, 0.55, 0.5]])
    out = np.asarray(_core.probe_grid_pairs(cfg, x, precision, pruned=True) if search
                     else _core.probe_grid_pairs(cfg, x, precision))
    assert out.shape == (0, 2)
    # two (and three) identical points: r = 0 < h
    assert grid_pairs(cfg, np.array([[0.5, 0.55, 0.5]] * 2), precision, search) == {(0, 1)}
    assert grid_pairs(cfg, np.array([[0.5, 0.55, 0.5]] * 3), precision, search) == {(0, 1), (0, 2), (1, 2)}
    # two points just inside / just outside h, in different cells
    h = c["h"]
    x = np.array([[0.5, 0.55, 0.5], [0.5 + 0.999 * h, 0.55, 0.5], [0.5 - 1.001 * h, 0.55, 0.5]])
    assert grid_pairs(cfg, x, precision, search) == {(0, 1)}


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("c", [SEED_CFG, ODD_CFG], ids=["seed", "odd"])
def test_points_on_box_faces(precision, c, search):
    h = c["h"]
    lo, hi = np.array(c["box_min"]), np.array(c["box_max"])
    rng = np.random.default_rng(11)
    x = uniform(rng, lo, hi, 2000)
    # put each point on one or more faces (faces, edges and corners)
    for a in range(3):
        sel = rng.random(len(x)) < 0.45
        x[sel, a] = np.where(rng.random(sel.sum()) < 0.5, lo[a], hi[a])
    corners = np.array([[lo[0] if i & 1 else hi[0], lo[1] if i & 2 else hi[1], lo[2] if i & 4 else hi[2]]
                        for i in range(8)])
    x = np.concatenate([x, corners, corners + 0.3 * h * np.sign(0.5 * (lo + hi) - corners)])
    check(cfg_of(c), x, precision, h, min_pairs=100, search=search)


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("c", [SEED_CFG, ODD_CFG], ids=["seed", "odd"])
def test_walls_off_points_outside_the_box(precision, c, search):
    # With walls off particles leave the box; their cells clamp to the border cells and the
    # search must stay exact.
    h = c["h"]
    lo, hi = np.array(c["box_min"]), np.array(c["box_max"])
    cfg = cfg_of(c, walls=False)
    rng = np.random.default_rng(3)
    near = uniform(rng, lo - 4 * h, hi + 4 * h, 1500)
    # clusters far outside: beyond a face, an edge and a corner (all clamp to the same cells)
    far = []
    for centre in (np.array([lo[0] - 50.0, 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])]),
                   np.array([hi[0] + 7.0, hi[1] + 7.0, 0.5 * (lo[2] + hi[2])]),
                   np.array([lo[0] - 3.0, lo[1] - 3.0, lo[2] - 3.0]),
                   hi + 0.5 * h):
        far.append(centre + rng.uniform(-1.5 * h, 1.5 * h, size=(150, 3)))
    # pairs straddling a face: one inside, one outside, at 0.9 h and 1.1 h
    mid = 0.5 * (lo + hi)
    straddle = []
    for a in range(3):
        for face, sgn in ((lo[a], -1), (hi[a], 1)):
            p = mid.copy(); p[a] = face - sgn * 0.45 * h
            q = mid.copy(); q[a] = face + sgn * 0.45 * h
            r = mid.copy(); r[a] = face + sgn * 0.65 * h
            straddle += [p, q, r]
    x = np.concatenate([near] + far + [np.array(straddle)])
    got = check(cfg, x, precision, h, min_pairs=1000, search=search)
    # sanity: there are pairs among the far points and among those straddling the faces
    n0 = len(near)
    assert any(i >= n0 and j < n0 + 600 for i, j in got)
    assert any(i >= n0 + 600 for i, j in got)
