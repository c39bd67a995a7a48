"""The neighbour grid (cell size h) against brute force: probe_grid_pairs must return exactly the
pairs i < j with |x_i - x_j| < h, whatever the point set: random, on cell borders, within a few
ulps of cell borders, all in one cell, on the box faces, and outside the box with walls off.

The core converts positions to the solver's precision and tests r^2 < Real(h*h) in that
precision. The reference here does the same conversion and decides each pair exactly (in float64
from float32 coordinates; from float64 ones to ~1e-16, far inside the band below). A pair whose
r^2 lies within a few ulps of h^2 can go either way with the core's rounding of r^2 (fused
multiply-adds), so such a pair may be reported or not, unless it is axis-aligned (two components
of the difference exactly 0), where r^2 = round(d * d) leaves no freedom and the answer is exact.

Every test runs with both layouts of the grid's starts (dense, tiled); the last ones take a box far
larger than a dense grid may be (a 30 m flume at h = 1 cm), whose grid is tiled unforced.

Cell borders: the issue's "multiples of h from box_min", and, where the core makes its cells a
little larger than h (_core.CELL_OVERSIZE), the multiples of its actual cell edge as well."""

import math

import numpy as np
import pytest

import sphcore
from helpers import GRID_LAYOUTS, runs_in_each_grid_layout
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


# Both layouts of the grid's starts (params.hpp: dense over the box, or tiled through a hash table),
# each test run in both: the box's size picks one (SPHCORE_GRID forces it).
LAYOUTS = list(GRID_LAYOUTS)


@pytest.fixture(params=LAYOUTS)
def layout(request, monkeypatch):
    monkeypatch.setenv("SPHCORE_GRID", request.param)
    return request.param


# The full 27-cell search and, where the core offers it, the pruned rows of the CUDA kernels; each
# in both layouts.
SEARCHES = [False] + (["pruned"] if "pruned" in (_core.probe_grid_pairs.__doc__ or "") else [])


@pytest.fixture(params=SEARCHES, ids=lambda m: "pruned" if m else "full")
def search(request, layout):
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


# --- Boxes far larger than their particles: the tiled grid ---
FLUME = dict(box_min=(0.0, 0.0, 0.0), box_max=(30.0, 1.0, 1.0), h=0.01)  # 3e7 cells: 7x a dense grid's most


def flume_points(rng, h):
    """A few thousand points in a corner (a block with its faces on cell borders and between them),
    a few near the far end, and one lone pair at mid-length."""
    corner = uniform(rng, np.array([0.0, 0.0, 0.0]), np.array([0.12, 0.08, 0.1]), 3000)
    far = uniform(rng, np.array([29.9, 0.9, 0.9]), np.array([30.0, 1.0, 1.0]), 300)
    lone = np.array([[15.0, 0.5, 0.5], [15.0 + 0.9 * h, 0.5, 0.5]])
    return np.concatenate([corner, far, lone])


def test_a_flume_is_beyond_a_dense_grid_and_tiled_unforced(monkeypatch):
    monkeypatch.delenv("SPHCORE_GRID", raising=False)
    lo, hi, h = FLUME["box_min"], FLUME["box_max"], FLUME["h"]
    cells = _core.grid_cells(lo, hi, h)
    assert cells == 2998 * 100 * 100 > 7 * _core.MAX_DENSE_GRID_CELLS  # ceil(L / (h (1 + 1/1024))) a side
    assert _core.grid_layout(lo, hi, h) == "tiled"
    assert _core.grid_layout(SEED_CFG["box_min"], SEED_CFG["box_max"], SEED_CFG["h"]) == "dense"
    monkeypatch.setenv("SPHCORE_GRID", "dense")
    with pytest.raises(ValueError, match="SPHCORE_GRID=dense takes grids of at most 4194304 cells; this scene's has 29980000"):
        _core.grid_layout(lo, hi, h)
    monkeypatch.setenv("SPHCORE_GRID", "hashed")
    with pytest.raises(ValueError, match="SPHCORE_GRID must be 'dense' or 'tiled', got 'hashed'"):
        _core.grid_layout(lo, hi, h)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_flume_pairs_match_brute_force(precision, layout, search):
    rng = np.random.default_rng(42)
    h = FLUME["h"]
    x = flume_points(rng, h)
    if layout == "dense":  # forced on a grid too large for it: refused, not run
        with pytest.raises(ValueError, match="SPHCORE_GRID=dense takes grids of at most"):
            grid_pairs(cfg_of(FLUME), x, precision, search)
        return
    got = check(cfg_of(FLUME), x, precision, h, min_pairs=15000, search=search)
    assert any(i >= 3000 and j >= 3000 for i, j in got)  # pairs at the far end
    assert (3300, 3301) in got  # the lone pair halfway along


@pytest.mark.parametrize("precision", PRECISIONS)
def test_tiles_on_row_and_tile_borders(precision, search):
    # Points on a line along x through many tiles (16 cells each) of a box whose rows (64 columns
    # a tile, 4 a cell) do not align with tiles: pairs across every tile border, and empty tiles
    # between occupied ones, in one row and at the row's ends (where a tile runs into the next row)
    c = dict(box_min=(0.0, 0.0, 0.0), box_max=(2.13, 0.1, 0.1), h=0.01)
    h, edge = c["h"], c["h"] * _core.CELL_OVERSIZE
    borders = np.arange(0, 14) * 16 * edge
    xs = np.concatenate([np.arange(0.0, 2.13, 0.37 * h), borders - 0.3 * h, borders + 0.3 * h, [2.13, 2.13 - 0.5 * h]])
    xs = xs[(xs >= 0) & (xs <= 2.13)]
    keep = np.floor(xs / (16 * edge)) % 3 != 1  # every third tile left empty
    line = np.stack([xs[keep], np.full(keep.sum(), 0.05), np.full(keep.sum(), 0.05)], axis=1)
    # and the same line at the top row and bottom row of y and z
    rows = [line + np.array([0.0, dy, dz]) for dy in (-0.05, 0.0, 0.0499) for dz in (-0.05, 0.0499)]
    check(cfg_of(c), np.concatenate([line] + rows), precision, h, min_pairs=100, search=search)


def flume_scene(precision="float64"):
    """The flume at h = 1 cm (3e7 cells) with a dam of 3,000 particles (spacing h / 2) in its first
    corner and 8 particles near the far end."""
    spacing = 0.005
    far = [{"min": [29.95, 0.0025, 0.45], "count": [2, 2, 2], "spacing": spacing}]
    return sphcore.load_scene("dam_break").replace(
        name="flume", precision=precision, box_min=[0.0, 0.0, 0.0], box_max=[30.0, 1.0, 1.0],
        smoothing_radius=0.01, particle_mass=1000.0 * spacing**3, time_step=0.00025,
        block=[{"min": [0.0025, 0.0025, 0.0025], "count": [10, 20, 15], "spacing": spacing}] + far)


def test_the_old_grid_limit_is_gone(monkeypatch):
    monkeypatch.delenv("SPHCORE_GRID", raising=False)
    s = flume_scene()
    assert _core.grid_cells(s.box_min, s.box_max, s.smoothing_radius) > _core.MAX_DENSE_GRID_CELLS
    sim = sphcore.Solver(s, backend="cpu")
    # memory follows the particles: the grid's bytes are a few hundred a particle, not the box's
    # 4 B a column (16 B a cell: 30 MB here)
    assert sim.memory()["grid"] < 200 * sim.n_particles < 16 * _core.grid_cells(s.box_min, s.box_max, s.smoothing_radius) / 10
    # a box whose keys cannot fit 64 bits still gets a clear error
    with pytest.raises(sphcore.SceneError, match=r"smoothing_radius.*grid cells.*64-bit keys hold at most"):
        s.replace(smoothing_radius=1e-7)
    with pytest.raises(ValueError, match="64-bit keys"):
        _core.grid_cells([0.0, 0.0, 0.0], [1.0, 1.0, 1.0], 1e-7)


def test_a_flume_runs_and_conserves_mass_and_stays_in_its_box(monkeypatch):
    monkeypatch.delenv("SPHCORE_GRID", raising=False)
    s = flume_scene()
    sim = sphcore.Solver(s, backend="cpu")
    n = sim.n_particles
    rho0 = sim.densities.copy()
    sim.step(300)
    x = sim.positions
    assert sim.n_particles == n and sim.stats()["finite"]
    lo, hi = np.array(s.box_min), np.array(s.box_max)
    assert np.all(x >= lo) and np.all(x <= hi)
    # the dam collapses (it moved), the far particles fall to the floor and stay at the far end
    assert np.abs(x[:3000] - s.initial_state()[0][:3000]).max() > 0.01
    assert np.all(x[3000:, 0] > 29.9) and np.all(x[3000:, 1] < 0.01)
    # the dam's density stays near its start (as a dam break's does)
    assert np.median(sim.densities[:3000]) == pytest.approx(np.median(rho0[:3000]), rel=0.05)


def test_flume_steps_are_the_same_bits_as_a_small_box(monkeypatch):
    """The dam of the flume alone in a small box (dense grid) and in the flume (tiled): its grid
    keys differ but not its particles' order within the dam, nor any sum: the same bits, with
    obstacles, foam and DFSPH's solves walking the grid too."""
    monkeypatch.delenv("SPHCORE_GRID", raising=False)
    block = [{"min": [0.005, 0.005, 0.005], "count": [10, 20, 15], "spacing": 0.01}]
    big = flume_scene().replace(block=block)
    small = big.replace(box_max=[0.4, 1.0, 1.0])
    assert _core.grid_layout(small.box_min, small.box_max, small.smoothing_radius) == "dense"
    for kw in [{}, {"pressure_solver": "dfsph"},
               {"obstacles": [{"shape": "box", "min": [0.15, 0.0, 0.0], "max": [0.2, 0.1, 1.0]}]}]:
        # walls along x at 0.4 in the small box would stop the flow: 40 steps stay short of them
        a, b = (sphcore.Solver(sc.replace(**kw), backend="cpu") for sc in (small, big))
        a.step(40)
        b.step(40)
        assert np.abs(a.positions - small.initial_state()[0]).max() > 1e-4  # it moved
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.velocities, b.velocities)
        np.testing.assert_array_equal(a.densities, b.densities)


@pytest.mark.parametrize("case", ["obstacles", "foam"])
def test_the_tiled_grid_gives_the_dense_grids_bits(monkeypatch, case):
    """Today's scenes forced into the tiled layout on the CPU: the same order, the same bits, the
    boundary particles' starts and the foam's walk included."""
    scene = {"obstacles": sphcore.load_scene("obstacle_dam_break").replace(
                 block=[{"min": [0.005, 0.005, 0.005], "count": [20, 30, 20], "spacing": 0.01}]),
             "foam": sphcore.load_scene("drop_in_pool")}[case]
    runs = runs_in_each_grid_layout(monkeypatch, scene, "cpu", 40, foam=case == "foam")
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)
