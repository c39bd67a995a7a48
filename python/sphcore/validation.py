"""Validation cases: what a simulated state measures, and how far that is from experiment or theory.

Measurements (from particle positions and pressures; pure NumPy, tested on synthetic particle sets
with known answers in tests/test_validation.py):

- `surge_front`: the leading edge of a collapsing column along the floor, from the back wall: the
  far end of the run of occupied bins (one spacing wide) that starts at the rearmost particle,
  plus half a spacing (a particle's extent). Droplets ahead of a gap are not the front.
- `residual_height`: the water height at the back wall: the highest particle within two spacings
  of it that has neighbours (not a droplet), plus half a spacing.
- `hydrostatic_errors`: pressures of a resting tank against p = rho g d, d the depth below the
  free surface (taken half a spacing above the top particles), layer by layer.

Cases:
- Martin & Moyce (1952), square column (sphcore/data/martin_moyce_1952_square*.csv, copies of
  the project's shared validation data, sources in their headers): `martin_moyce_scene` builds it at a resolution, `martin_moyce_errors`
  compares a run's front and residual height with the measurements, with and without a fitted
  time shift for the front (the gate's opening); `settle_behind_gate` gives the column the
  experiment's start, water at rest behind the gate.
- the hydrostatic tank: `hydrostatic_scene`.
- droplets in zero gravity (surface tension): `relaxed_droplet`, `mode2_oscillation` (Rayleigh's
  mode 2: its frequency, and the surface's energy per unit area from the kinetic energy it trades
  for area, `surface_energy_sigma`, with `mode2_area` and `spheroid_area`), `virial_pressure`.
- SPHERIC test 2 (Kleefsman et al. 2005; sphcore/data/spheric_test2_heights.csv, its source in its
  header): the scene obstacle_dam_break, `gauge_heights` (the water height at the four gauges: the
  highest particle within a spacing of each, plus half a spacing), `run_spheric2` and
  `spheric2_errors` (arrival times and height errors against the measured series).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .scene import Dfsph, Scene, load_scene

# Martin & Moyce's square column: height = width = a = 2.25 in.
MARTIN_MOYCE_A = 0.05715
DATA = Path(__file__).parent / "data"


def _run_end(occupied: np.ndarray) -> int:
    """Index of the last True of the run of Trues starting at index 0 (-1 if occupied[0] is False)."""
    gaps = np.flatnonzero(~occupied)
    return (len(occupied) if gaps.size == 0 else int(gaps[0])) - 1


def surge_front(positions, spacing: float, back: float = 0.0, axis: int = 0) -> float:
    """Distance from the back wall (coordinate `back` along `axis`) to the surge front [m]: the far
    end of the run of occupied bins that starts at the rearmost particle."""
    x = np.asarray(positions, dtype=np.float64)[:, axis] - back
    if len(x) == 0:
        raise ValueError("surge_front: no particles")
    bins = np.floor((x - x.min()) / spacing + 0.5).astype(np.int64)  # a lattice row falls mid-bin
    occupied = np.zeros(bins.max() + 2, dtype=bool)
    occupied[bins] = True
    return float(x[bins <= _run_end(occupied)].max() + 0.5 * spacing)


def residual_height(positions, spacing: float, back: float = 0.0, floor: float = 0.0,
                    axis: int = 0, up: int = 1, min_neighbours: int = 3) -> float:
    """Height above the floor of the water at the back wall [m] (0 if none there): the highest of
    the particles within two spacings of the wall that have at least `min_neighbours` others
    within two spacings (so a droplet flying past is not the water), plus half a spacing."""
    p = np.asarray(positions, dtype=np.float64)
    near = np.flatnonzero(p[:, axis] - back < 2.0 * spacing)
    if near.size == 0:
        return 0.0
    for i in near[np.argsort(-p[near, up])]:  # highest first
        d2 = np.einsum("ij,ij->i", p - p[i], p - p[i])
        if (d2 < (2.0 * spacing) ** 2).sum() - 1 >= min_neighbours:
            return float(p[i, up] - floor + 0.5 * spacing)
    return 0.0


def hydrostatic_errors(positions, pressures, scene: Scene, spacing: float) -> dict:
    """A resting tank's pressures against rho0 g d, d the depth below the surface (half a spacing
    above the highest particle), layer by layer (layers one spacing thick from the lowest particle;
    a layer's mean pressure against rho0 g at its mean depth, which averages the particles'
    pressure noise out): the bottom layer's error and the largest error of the layers deeper than
    two smoothing radii, both relative to rho0 g H (H: the water's depth)."""
    y = np.asarray(positions, dtype=np.float64)[:, 1]
    p = np.asarray(pressures, dtype=np.float64)
    g = abs(scene.gravity[1])
    surface = y.max() + 0.5 * spacing
    scale = scene.rest_density * g * (surface - scene.box_min[1])
    layer = np.floor((y - y.min()) / spacing + 0.5).astype(np.int64)
    counts = np.bincount(layer)
    filled = counts > 0
    mean_p = np.bincount(layer, weights=p)[filled] / counts[filled]
    mean_depth = surface - np.bincount(layer, weights=y)[filled] / counts[filled]
    error = (mean_p - scene.rest_density * g * mean_depth) / scale
    deep = mean_depth > 2 * scene.smoothing_radius
    return {"bottom_pressure_error": float(error[0]),
            "profile_pressure_error": float(np.abs(error[deep]).max()) if deep.any() else float("nan"),
            "depth": float(surface - scene.box_min[1])}


# --- Martin & Moyce (1952) -------------------------------------------------------------------


def read_table(path) -> tuple[list[str], np.ndarray]:
    """A validation CSV's header row and numbers ('#' lines, the source, skipped)."""
    rows = [line.split(",") for line in Path(path).read_text(encoding="utf-8").splitlines()
            if line.strip() and not line.startswith("#")]
    return [c.strip() for c in rows[0]], np.array([[float(v) for v in row] for row in rows[1:]])


def read_csv(path) -> np.ndarray:
    """The numbers of a validation CSV: '#' lines (the source) and the header row skipped."""
    return read_table(path)[1]


def martin_moyce_data() -> tuple[np.ndarray, np.ndarray]:
    """(front: rows T, Z), (height: rows tau, H) of the square column (non-dimensional)."""
    return read_csv(DATA / "martin_moyce_1952_square.csv"), read_csv(DATA / "martin_moyce_1952_square_height.csv")


def martin_moyce_scene(particles_per_width: int = 16, precision: str = "float32", **changes) -> Scene:
    """The square column of side a = 2.25 in at `particles_per_width` particles across, 4 particles
    deep between walls (a slab: the experiment is 2D), in a 6 a x 2 a tank; `changes` are further
    scene fields (time_step, time_stepping, cfl_factor, gas_constant, ...)."""
    n = int(particles_per_width)
    if n < 4:
        raise ValueError(f"particles_per_width must be >= 4, got {particles_per_width!r}")
    base = load_scene("martin_moyce")
    spacing = MARTIN_MOYCE_A / n
    depth = 4 * spacing
    fields = dict(
        precision=precision, smoothing_radius=2 * spacing, particle_mass=base.rest_density * spacing**3,
        box_max=[6 * MARTIN_MOYCE_A, 2 * MARTIN_MOYCE_A, depth],
        block=[dict(min=[0.5 * spacing] * 3, count=[n, n, 4], spacing=spacing)])
    fields.update(changes)
    return base.replace(**fields)


def martin_moyce_errors(times, fronts, heights, a: float = MARTIN_MOYCE_A, t_max: float = 3.0,
                        max_shift: float = 0.5) -> dict:
    """A run's surge fronts and residual heights [m] at `times` [s] against the measurements:
    the largest |Z_sim - Z| over the measured T <= t_max (in units of a: 0.05 = 5% of the column
    width), also with the simulated times shifted by the best T shift in [-max_shift, max_shift]
    (the gate's opening delays the experiment), and the largest |H_sim - H| over the measured tau
    the run covers, as it is and at the front's shift (fitted on the front alone: the gate delays
    both, so the height at that shift is a check the fit did not see)."""
    scale = math.sqrt(9.81 / a)
    T = np.asarray(times, dtype=np.float64) * scale
    Z = np.asarray(fronts, dtype=np.float64) / a
    Hs = np.asarray(heights, dtype=np.float64) / a
    front, height = martin_moyce_data()
    use = front[:, 0] <= t_max

    def front_error(shift: float) -> float:
        t = front[use, 0] - shift  # the run at T_exp - shift
        inside = (t >= T[0]) & (t <= T[-1])
        if not inside.any():
            return math.inf
        return float(np.abs(np.interp(t[inside], T, Z) - front[use, 1][inside]).max())

    shifts = np.linspace(-max_shift, max_shift, 201)
    errors = [front_error(s) for s in shifts]
    best = int(np.argmin(errors))

    def height_error(shift: float) -> float:
        tau = height[:, 0] - shift
        inside = (tau >= T[0]) & (tau <= T[-1])
        return float(np.abs(np.interp(tau[inside], T, Hs) - height[inside, 1]).max())

    return {"front_error": front_error(0.0), "front_error_shifted": float(errors[best]),
            "shift": float(shifts[best]), "height_error": height_error(0.0),
            "height_error_shifted": height_error(float(shifts[best]))}


# The settling behind the gate: the velocities are zeroed every SETTLE_DAMP_EVERY seconds, about
# an acoustic crossing of the column (a / c = 5.4 ms at the scene's c = 10.6 m/s), for SETTLE
# seconds (2.6 free-fall times sqrt(a / g)).
SETTLE, SETTLE_DAMP_EVERY = 0.2, 0.005


def settle_behind_gate(scene: Scene, backend: str = "auto", seconds: float = SETTLE,
                       damp_every: float = SETTLE_DAMP_EVERY) -> dict:
    """The column at rest behind the gate, as the experiment starts: the scene in a box cut at the
    column's far face (x = a, the gate; the scene's own walls there), relaxed by kinetic damping
    (stepped for `damp_every` seconds, its velocities then zeroed, `seconds` in all), so that it
    starts from the equilibrium of its own discretisation (its walls' share of the density, its
    equation of state's compression under its weight) rather than from the lattice, which that
    equilibrium is not: the lattice's poly6 sum at h = 2 spacings is 1.0098 rho0, and with analytic
    walls the layer beside a face sums to more, so released at once it bursts up (bench/NOTES.md,
    "Accuracy: what the validation cases found"). Returns the positions, the rms speed the last
    interval left [m/s] and the wall time [s]."""
    import time

    from .solver import Solver

    if not (seconds > 0 and math.isfinite(seconds) and damp_every > 0 and damp_every <= seconds):
        raise ValueError(f"settle_behind_gate: need 0 < damp_every <= seconds, finite; got seconds={seconds!r}, "
                         f"damp_every={damp_every!r}")
    box_max = list(scene.box_max)
    box_max[0] = scene.box_min[0] + MARTIN_MOYCE_A
    sim = Solver(scene.replace(box_max=box_max), backend=backend)
    start = time.perf_counter()
    speed = damp_to_rest(sim, seconds, damp_every)
    return {"positions": sim.positions, "settled_speed": speed, "wall_s": time.perf_counter() - start}


def damp_to_rest(sim, seconds: float = SETTLE, damp_every: float = SETTLE_DAMP_EVERY) -> float:
    """Kinetic damping: steps `sim` for `damp_every` seconds and zeroes its velocities, `seconds` in
    all. Returns the rms speed [m/s] the last interval left."""
    speed = 0.0
    for _ in range(max(1, round(seconds / damp_every))):
        sim.advance(damp_every)
        v = sim.velocities.astype(np.float64)
        speed = float(np.sqrt((v * v).sum(axis=1).mean()))
        sim.set_state(sim.positions, np.zeros_like(v))
    return speed


def run_martin_moyce(scene: Scene, backend: str = "auto", t_max: float = 3.2, samples: int = 65,
                     settle: bool = True) -> dict:
    """Runs the column to T = t_max, measuring front and residual height at `samples` times: the
    errors (martin_moyce_errors), the wall time [s] and the steps taken of the collapse. With
    `settle`, it starts from the column settled behind the gate (settle_behind_gate; its wall time
    and the rms speed it left are `settle_wall_s` and `settled_speed`), else from the lattice (what
    settling changes: bench/NOTES.md, "Accuracy: what the validation cases found")."""
    import time

    from .solver import Solver

    a = MARTIN_MOYCE_A
    spacing = float(scene.blocks[0].spacing)
    settled = settle_behind_gate(scene, backend) if settle else None
    sim = Solver(scene, backend=backend, positions=None if settled is None else settled["positions"])
    times = np.linspace(0.0, t_max / math.sqrt(9.81 / a), samples)
    fronts, heights = [], []
    wall = 0.0
    for k, t in enumerate(times):
        if k:
            start = time.perf_counter()
            sim.advance(t - sim.time)
            wall += time.perf_counter() - start
        x = sim.positions
        fronts.append(surge_front(x, spacing))
        heights.append(residual_height(x, spacing))
    out = {**martin_moyce_errors(times, fronts, heights), "wall_s": wall, "steps": sim.steps,
           "particles": sim.n_particles, "times": times, "fronts": np.array(fronts), "heights": np.array(heights)}
    if settled is not None:
        out.update(settle_wall_s=settled["wall_s"], settled_speed=settled["settled_speed"])
    return out


# --- the hydrostatic tank ----------------------------------------------------------------------

HYDROSTATIC_DEPTH = 0.2


# Where the tank's knobs start from (the accuracy sweep's and the tests'): the starting project's
# method, WCSPH with clamp walls ("seed", the old name of "clamp"). The built-in scene's own
# defaults are the sweep's cheapest setting within 5% instead (DFSPH).
SEED_TANK_METHOD = dict(pressure_solver="wcsph", wall_boundary="seed", time_step=0.001, dfsph=Dfsph())


def hydrostatic_scene(particles_per_depth: int = 20, precision: str = "float32", **changes) -> Scene:
    """The resting tank (scenes/hydrostatic_tank.toml) with `particles_per_depth` particles over its
    0.2 m depth and half as many across each way, stepped by the seed's method (SEED_TANK_METHOD);
    `changes` are further scene fields."""
    n = int(particles_per_depth)
    if n < 4 or n % 2:
        raise ValueError(f"particles_per_depth must be even and >= 4, got {particles_per_depth!r}")
    base = load_scene("hydrostatic_tank")
    spacing = HYDROSTATIC_DEPTH / n
    fields = dict(SEED_TANK_METHOD, precision=precision, smoothing_radius=2 * spacing,
                  particle_mass=base.rest_density * spacing**3,
                  block=[dict(min=[0.5 * spacing] * 3, count=[n // 2, n, n // 2], spacing=spacing)])
    fields.update(changes)
    return base.replace(**fields)


def run_hydrostatic(scene: Scene, backend: str = "auto", settle: float = 1.0, window: float = 0.4) -> dict:
    """Settles the tank for `settle` seconds, then measures it over the whole steps of the solver's
    own size that cover the next `window` seconds (0: the state advance() lands on):
    hydrostatic_errors of the particles' positions and pressures averaged over those steps (each
    weighted by its dt), the depth's error against the depth the water fills at rest density (the
    kernel's missing neighbours beside clamp walls make the water there look thin, and it packs
    closer than rho0), the mean density error, the wall time [s] and the steps taken (both with the
    measuring steps).

    Why whole steps: DFSPH's pressure is the impulse its solves apply over a step, which also
    removes the compression the last step's solve left (up to its tolerance) within this step, as a
    k that grows as 1 / dt^2; advance() splits its last two steps so as to land on its end time, so
    the state it lands on overstates the pressure. Why 0.4 s: the settled tank still sloshes, its
    slowest mode (omega^2 = g k tanh(k H), k = pi / L) taking 0.36 s in the 0.1 m wide tank, and an
    equation of state's tank breathes (4 H / c = 40 ms, 20 deep); shorter windows scatter (both:
    bench/NOTES.md, "Accuracy: what the validation cases found")."""
    import time

    from .solver import Solver

    if not (window >= 0 and math.isfinite(window)):
        raise ValueError(f"window must be a finite number of seconds >= 0, got {window!r}")
    sim = Solver(scene, backend=backend)
    start = time.perf_counter()
    sim.advance(settle)
    if window > 0:
        x, p, covered = np.zeros((sim.n_particles, 3)), np.zeros(sim.n_particles), 0.0
        while covered < window:
            sim.step(1)
            dt = float(sim.stats()["dt"])
            x += dt * sim.positions.astype(np.float64)  # (a float times a float32 array stays float32)
            p += dt * sim.pressures.astype(np.float64)
            covered += dt
        x, p = x / covered, p / covered
    else:
        x, p = sim.positions.astype(np.float64), sim.pressures.astype(np.float64)
    wall = time.perf_counter() - start
    spacing = float(scene.blocks[0].spacing)
    rho = sim.densities.astype(np.float64)
    errors = hydrostatic_errors(x, p, scene, spacing)
    # the depth the water's mass fills at rest density over the tank's floor
    floor = (scene.box_max[0] - scene.box_min[0]) * (scene.box_max[2] - scene.box_min[2])
    depth = sim.n_particles * scene.particle_mass / (scene.rest_density * floor)
    return {**errors, "depth_error": errors["depth"] / depth - 1,
            "density_error": float(np.abs(rho / scene.rest_density - 1).mean()), "wall_s": wall,
            "steps": sim.steps, "particles": sim.n_particles}


# --- SPHERIC test 2 (Kleefsman et al. 2005) ------------------------------------------------------

# The MARIN experiment's water-height gauges: x [m] at the tank's mid-width, by the data's columns.
SPHERIC2_GAUGES = {"H_x0.496_m": 0.496, "H_x0.992_m": 0.992, "H_x1.488_m": 1.488, "H_x2.638_m": 2.638}
SPHERIC2_WET = 0.02  # m: the height at which the front counts as arrived at a gauge


def spheric2_data() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(t [s], {gauge: measured height [m]}) of SPHERIC test 2 (sphcore/data/spheric_test2_heights.csv)."""
    header, values = read_table(DATA / "spheric_test2_heights.csv")
    return values[:, 0], {g: values[:, header.index(g)] for g in SPHERIC2_GAUGES}


def gauge_heights(positions, spacing: float, mid_z: float, floor: float = 0.0,
                  gauges: dict[str, float] | None = None) -> dict[str, float]:
    """The water height at each gauge ({name: x [m]}; default SPHERIC2_GAUGES): the highest particle
    within one spacing of the gauge's (x, mid_z), plus half a spacing (a particle's extent), above the
    floor; 0 where none is."""
    x = np.asarray(positions, dtype=np.float64)
    out = {}
    for g, gx in (SPHERIC2_GAUGES if gauges is None else gauges).items():
        near = (np.abs(x[:, 0] - gx) < spacing) & (np.abs(x[:, 2] - mid_z) < spacing)
        out[g] = float(x[near, 1].max() + 0.5 * spacing - floor) if near.any() else 0.0
    return out


def first_wet(times, heights, wet: float = SPHERIC2_WET) -> float:
    """The first time a height series passes `wet` (nan if it never does)."""
    above = np.nonzero(np.asarray(heights) > wet)[0]
    return float(np.asarray(times)[above[0]]) if len(above) else float("nan")


def spheric2_errors(times, heights: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Per gauge, a run's height series (sampled at `times`) against the measurements over the same
    span: when the front arrives (simulated, measured), the RMS and mean height error [m], and the
    largest measured height."""
    t = np.asarray(times, dtype=np.float64)
    t_data, h_data = spheric2_data()
    span = t_data <= t[-1]
    out = {}
    for g in SPHERIC2_GAUGES:
        diff = np.asarray(heights[g], dtype=np.float64) - np.interp(t, t_data, h_data[g])
        out[g] = {"wets_at": first_wet(t, heights[g]), "wets_at_measured": first_wet(t_data[span], h_data[g][span]),
                  "rms_error": float(np.sqrt(np.mean(diff**2))), "mean_error": float(diff.mean()),
                  "largest_measured": float(h_data[g][span].max())}
    return out


def run_spheric2(scene: Scene, backend: str = "auto", until: float = 6.0, sample: float = 0.01) -> dict:
    """Runs the SPHERIC test 2 scene (obstacle_dam_break) to `until`, sampling the gauges every
    `sample` seconds: spheric2_errors of the run, its wall time [s], steps, particles and backend."""
    import time

    from .solver import Solver

    if not (until > 0 and sample > 0 and math.isfinite(until) and math.isfinite(sample)):
        raise ValueError(f"until and sample must be finite numbers of seconds > 0, got {until!r} and {sample!r}")
    spacing = float(scene.blocks[0].spacing)
    mid_z = 0.5 * (scene.box_min[2] + scene.box_max[2])
    sim = Solver(scene, backend=backend)
    times, samples = [0.0], [gauge_heights(sim.positions, spacing, mid_z, scene.box_min[1])]
    start = time.perf_counter()
    while sim.time < until - 1e-9:
        sim.advance(sample)
        times.append(sim.time)
        samples.append(gauge_heights(sim.positions, spacing, mid_z, scene.box_min[1]))
    wall = time.perf_counter() - start
    heights = {g: np.array([h[g] for h in samples]) for g in SPHERIC2_GAUGES}
    return {"gauges": spheric2_errors(times, heights), "wall_s": wall, "steps": sim.steps,
            "particles": sim.n_particles, "backend": sim.backend}


# --- oscillations -------------------------------------------------------------------------------


def oscillation_frequency(times, signal, crossings: int = 6, least: int = 3) -> float:
    """Angular frequency [rad/s] of a sampled oscillation about 0: 2 pi over the median of its full
    periods (zero crossing k to k + 2, each crossing placed by linear interpolation between the
    samples either side) among its first `crossings` crossings, the early ones, before a damped
    oscillation sinks into noise. Full periods, not half ones: an offset of the signal's mean
    lengthens every other half period, and the median of those picks one kind. NaN with fewer than
    `least` crossings (at least 3: one full period)."""
    if not 3 <= least <= crossings:
        raise ValueError(f"least must be from 3 to crossings ({crossings}), got {least!r}")
    t, q = np.asarray(times, dtype=np.float64), np.asarray(signal, dtype=np.float64)
    i = np.flatnonzero(np.sign(q[1:]) != np.sign(q[:-1]))[:crossings]
    if len(i) < least:
        return math.nan
    at = t[i] - q[i] * (t[i + 1] - t[i]) / (q[i + 1] - q[i])
    return 2 * math.pi / float(np.median(at[2:] - at[:-2]))


# --- droplets: what surface tension's gamma gives ---------------------------------------------


def spheroid_area(equatorial: float, polar: float) -> float:
    """Surface area [m^2] of the spheroid with semi-axes (equatorial, equatorial, polar)."""
    a, c = float(equatorial), float(polar)
    if not (a > 0 and c > 0 and math.isfinite(a) and math.isfinite(c)):
        raise ValueError(f"spheroid_area: semi-axes must be positive and finite, got {equatorial!r}, {polar!r}")
    if abs(c - a) <= 1e-9 * a:
        return 4 * math.pi * a * a
    if c > a:  # prolate
        e = math.sqrt(1 - (a / c) ** 2)
        return 2 * math.pi * a * a * (1 + c / (a * e) * math.asin(e))
    e = math.sqrt(1 - (c / a) ** 2)  # oblate
    return 2 * math.pi * a * a * (1 + (1 - e * e) / e * math.atanh(e))


def mode2_area(positions, rest_positions, radius: float, axis: int = 2) -> float:
    """Surface area [m^2] of a droplet deformed in mode 2 about `axis`: the spheroid of the volume of
    a ball of `radius` (the droplet's volume radius) whose polar and equatorial semi-axes stretch from
    `radius` as the particles' second moments along and across `axis` do from those of
    `rest_positions` (the same droplet round). For an affine deformation (mode 2's flow, a uniform
    strain) this is the deformed surface's area, whatever the particles' arrangement."""
    if axis not in (0, 1, 2):
        raise ValueError(f"mode2_area: axis must be 0, 1 or 2, got {axis!r}")

    def moments(x):
        d = np.asarray(x, dtype=np.float64)
        d = d - d.mean(axis=0)
        across = [k for k in range(3) if k != axis]
        return (d[:, axis] ** 2).mean(), 0.5 * ((d[:, across[0]] ** 2).mean() + (d[:, across[1]] ** 2).mean())
    (along, across), (along0, across0) = moments(positions), moments(rest_positions)
    c, a = math.sqrt(along / along0), math.sqrt(across / across0)
    keep = (a * a * c) ** (-1 / 3)  # the volume stays the ball's
    return spheroid_area(radius * a * keep, radius * c * keep)


def surface_energy_sigma(times, kinetic, areas) -> tuple[float, float]:
    """The surface tension [N/m] of a freely oscillating droplet from its energy balance, with no use
    of its frequency: the kinetic energy K(t) it trades for surface area A(t) is sigma (A - A(0)), the
    surface's energy per unit area (the thermodynamic sigma), less a viscous loss in proportion to
    K (exact for mode 2, whose flow is a uniform strain): the least-squares fit of
    K(t) = K0 - sigma (A(t) - A(0)) - lam int_0^t K dt' (K0 fitted too). Returns (sigma, lam [1/s]:
    the rate at which the oscillation's energy decays)."""
    t, k, a = (np.asarray(v, dtype=np.float64) for v in (times, kinetic, areas))
    if not (t.shape == k.shape == a.shape and t.ndim == 1 and len(t) >= 4):
        raise ValueError(f"surface_energy_sigma: need times, kinetic and areas of one length >= 4, got "
                         f"shapes {t.shape}, {k.shape}, {a.shape}")
    spent = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * np.diff(t))])
    design = np.stack([np.ones_like(t), -(a - a[0]), -spent], axis=1)
    _, sigma, lam = np.linalg.lstsq(design, k, rcond=None)[0]
    return float(sigma), float(lam)


def rayleigh_mode2_omega(sigma: float, rho: float, radius: float) -> float:
    """Rayleigh's mode-2 angular frequency [rad/s] of a droplet: omega^2 = 8 sigma / (rho R^3)."""
    return math.sqrt(8 * sigma / (rho * radius**3)) if sigma > 0 else math.nan


DROPLET_SPACING = 0.01  # the seed's lattice: h = 2 spacings


def droplet_scene(radius: float, gamma: float, viscosity: float, pressure_force: str = "average",
                  precision: str = "float32") -> Scene:
    """The seed's fluid in zero gravity, with surface tension gamma and the given viscosity, in a box
    that leaves a droplet of `radius` [m] at its centre far from the walls (its particles are given
    to the solver: the scene's block is a placeholder)."""
    side = 4 * radius + 0.2
    return load_scene("seed_cube").replace(
        pressure_force=pressure_force, gravity=[0.0, 0.0, 0.0], effects=["viscosity", "surface_tension"],
        viscosity=viscosity, surface_tension=gamma, clamp_negative_pressure=True, box_min=[0.0] * 3,
        box_max=[side] * 3, time_step=4e-4, precision=precision,
        block=[dict(min=[0.05] * 3, count=[2, 2, 2], spacing=DROPLET_SPACING)])


def relaxed_droplet(spacings: float, gamma: float = 1.0, backend: str = "auto", seed: int = 1, relax: float = 0.6,
                    pressure_force: str = "average", precision: str = "float32"):
    """A droplet at rest: the seed's lattice cut to a ball of `spacings` spacings at the box's centre,
    jittered by up to a quarter spacing (random `seed`), relaxed `relax` seconds at viscosity 1.
    Returns (the Solver, the volume radius [m]: of the particles' lattice cells)."""
    from .solver import Solver

    if not spacings >= 2:
        raise ValueError(f"relaxed_droplet: spacings must be >= 2, got {spacings!r}")
    radius = spacings * DROPLET_SPACING
    scene = droplet_scene(radius, gamma, 1.0, pressure_force, precision)
    g = np.arange(-radius, radius + 1e-9, DROPLET_SPACING)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    x = x[np.linalg.norm(x, axis=1) <= radius] + 0.5 * scene.box_max[0]
    x = x + np.random.default_rng(seed).uniform(-0.25, 0.25, x.shape) * DROPLET_SPACING
    sim = Solver(scene, backend=backend, positions=x, velocities=np.zeros_like(x))
    sim.advance(relax)
    return sim, (len(x) * DROPLET_SPACING**3 * 3 / (4 * math.pi)) ** (1 / 3)


def mode2_oscillation(relaxed, radius: float, push: float = 0.1, duration: float = 1.2, sample: float = 0.004,
                      viscosity: float = 0.3, crossings: int = 6) -> dict:
    """A droplet's mode-2 oscillation from the state of `relaxed` (a Solver of droplet_scene, e.g.
    relaxed_droplet's): given the mode-2 flow v = A (-x/2, -y/2, z), A `push` times the frequency
    that 8 N/m per unit gamma would give (0.1: about 10% deformation), and run `duration` seconds at
    `viscosity`, sampled every `sample` seconds. Returns omega [rad/s] (oscillation_frequency of
    <z^2> - (<x^2> + <y^2>) / 2 about its late mean; NaN with fewer than 4 crossings), sigma_rayleigh
    (Rayleigh's sigma for that omega, omega^2 rho R^3 / 8), sigma_energy (the surface's energy per
    unit area, from the energy balance over the first period, surface_energy_sigma, which uses no
    frequency: NaN with omega), omega_rayleigh (Rayleigh's omega for sigma_energy: issue 6's check
    holds omega against it), the fit's loss rate [1/s], and the sampled series."""
    from .solver import Solver

    scene = relaxed.scene.replace(viscosity=viscosity)
    rho0 = scene.rest_density
    rest = relaxed.positions.astype(np.float64)
    d = rest - rest.mean(axis=0)
    speed = push * rayleigh_mode2_omega(8.0 * scene.surface_tension, rho0, radius)
    v = speed * np.stack([-d[:, 0] / 2, -d[:, 1] / 2, d[:, 2]], axis=1)
    run = Solver(scene, backend=relaxed.backend, positions=rest, velocities=v)
    m = scene.particle_mass
    t, q, kinetic, area = [0.0], [0.0], [0.5 * m * float((v * v).sum())], [4 * math.pi * radius**2]
    while run.time < duration - 1e-9:
        run.advance(sample)
        x, u = run.positions.astype(np.float64), run.velocities.astype(np.float64)
        d = x - x.mean(axis=0)
        t.append(run.time)
        q.append(float((d[:, 2] ** 2).mean() - 0.5 * ((d[:, 0] ** 2).mean() + (d[:, 1] ** 2).mean())))
        kinetic.append(0.5 * m * float(((u - u.mean(axis=0)) ** 2).sum()))
        area.append(mode2_area(x, rest, radius))
    t, q, kinetic, area = (np.array(a) for a in (t, q, kinetic, area))
    omega = oscillation_frequency(t[1:], q[1:] - q[len(q) // 2:].mean(), crossings=crossings, least=4)
    sigma, loss = math.nan, math.nan
    if math.isfinite(omega):
        # the fit's window, one period: its sigma is steady over windows of a half to a few periods
        # (bench/NOTES.md, "Surface tension: what its gamma is in N/m")
        first = t <= 2 * math.pi / omega
        sigma, loss = surface_energy_sigma(t[first], kinetic[first], area[first])
    return {"omega": omega, "sigma_rayleigh": omega**2 * rho0 * radius**3 / 8, "sigma_energy": sigma,
            "omega_rayleigh": rayleigh_mode2_omega(sigma, rho0, radius),
            "loss_rate": loss, "times": t, "deformation": q, "kinetic": kinetic, "area": area}


# --- mechanical (virial) pressure --------------------------------------------------------------


def virial_pressure(sim, centre, radius: float) -> float:
    """The mechanical pressure inside the sphere (centre, radius) of a solver's state [Pa]: the
    Irving-Kirkwood virial (1 / 3V) (sum_i m |v_i|^2 + sum_pairs x_ij . F_ij), each pair weighted by
    the share of its two particles inside, with F_ij the pair forces the solver applies (core
    stages.hpp, effects.hpp: pressure in the scene's form, viscosity, surface tension), in float64. Unlike the
    equation of state's pressure it counts every force that holds the fluid together, so that a
    droplet's is Laplace's 2 sigma / R."""
    from . import _core
    from .solver import _config

    scene = sim.scene
    unsupported = set(scene.effects) - {"gravity", "viscosity", "surface_tension"}
    if unsupported:
        raise ValueError(f"virial_pressure: the effects {sorted(unsupported)} are not counted")
    h, m = scene.smoothing_radius, scene.particle_mass
    x = sim.positions.astype(np.float64)
    v = sim.velocities.astype(np.float64)
    rho = sim.densities.astype(np.float64)
    p = sim.pressures.astype(np.float64)
    pairs = _core.probe_grid_pairs(_config(scene), x, "float64").astype(np.int64)
    i, j = pairs[:, 0], pairs[:, 1]
    d = x[i] - x[j]
    r = np.linalg.norm(d, axis=1)
    keep = r > 1e-6 * h
    i, j, d, r = i[keep], j[keep], d[keep], r[keep]
    grad_over_r = -45.0 / (math.pi * h**6) * (h - r) ** 2 / r  # grad W_spiky = grad_over_r x_ij
    dot = np.zeros(len(r))
    # pressure: F_ij = -m^2 (p_i + p_j) / (2 rho_i rho_j) grad W (seed), -m^2 (p_i / rho_i^2 + p_j / rho_j^2) grad W (monaghan)
    if scene.pressure_force == "monaghan":
        dot += -m * m * (p[i] / rho[i] ** 2 + p[j] / rho[j] ** 2) * grad_over_r * r * r
    else:
        dot += -m * m * (p[i] + p[j]) / (2 * rho[i] * rho[j]) * grad_over_r * r * r
    if "viscosity" in scene.effects:  # F_ij = mu m^2 lap W (v_j - v_i) / (rho_i rho_j)
        lap = 45.0 / (math.pi * h**6) * (h - r)
        dot += scene.viscosity * m * m * lap / (rho[i] * rho[j]) * np.einsum("ij,ij->i", d, v[j] - v[i])
    if "surface_tension" in scene.effects:
        # normals n_i = h sum_j m / rho_j grad W(x_i - x_j); F_ij = -gamma m K_ij (m C(r) x_ij / r + n_i - n_j)
        n = np.zeros_like(x)
        g = grad_over_r[:, None] * d
        np.add.at(n, i, h * m / rho[j][:, None] * g)
        np.add.at(n, j, -h * m / rho[i][:, None] * g)
        c = 32.0 / (math.pi * h**9) * np.where(r > 0.5 * h, (h - r) ** 3 * r**3, 2 * (h - r) ** 3 * r**3 - h**6 / 64)
        k = -scene.surface_tension * m * 2 * scene.rest_density / (rho[i] + rho[j])
        dot += k * (m * c * r + np.einsum("ij,ij->i", d, n[i] - n[j]))
    inside = np.linalg.norm(x - np.asarray(centre), axis=1) < radius
    share = 0.5 * (inside[i].astype(float) + inside[j].astype(float))
    volume = 4.0 / 3.0 * math.pi * radius**3
    kinetic = m * np.einsum("ij,ij->i", v[inside], v[inside]).sum()
    return float((kinetic + (share * dot).sum()) / (3 * volume))
