"""Regular waves from a wave maker: the linear theory a flume is held to, how a run's waves are
measured, and the flume that issue 42's validation runs (piston and flap, three kd).

Theory (small-amplitude waves on water of constant depth d, gravity g; Dean & Dalrymple 1991,
"Water Wave Mechanics for Engineers and Scientists", World Scientific, ch. 3 and 6):

- `wavenumber`: the linear dispersion relation omega^2 = g k tanh(k d), solved for k given omega
  and d: Newton's method on x tanh x = y (x = k d, y = omega^2 d / g) from Fenton & McKee's
  explicit approximation x0 = y coth(y^(3/4))^(2/3) (Coastal Eng. 14 (1990) 499, within 1.5%),
  safeguarded by the bracket max(y, sqrt y) <= x <= max(y, sqrt y) + 1 (x tanh x < x and < x^2,
  and the upper end's x tanh x exceeds y). `period`: the inverse, T for a given k d.
- `group_velocity`: c_g = (c / 2) (1 + 2 k d / sinh 2 k d), c = omega / k: the speed of the wave
  train's front (and of its energy).
- `piston_height_to_stroke`, `flap_height_to_stroke`: Biesel's transfer functions (Biesel & Suquet
  1951, La Houille Blanche 6; Dean & Dalrymple 1991 sec. 6.2, the plane wave maker), the
  progressive wave's height H over the paddle's stroke S (its displacement peak to peak at the still
  water level) far from the paddle, where the evanescent modes (decaying as exp(-k_n x), k_n d > pi
  / 2) have died out:
      piston:                H / S = 2 (cosh 2kd - 1) / (sinh 2kd + 2kd)
      flap hinged at the bed: H / S = 4 sinh kd (1 - cosh kd + kd sinh kd) / (kd (sinh 2kd + 2kd)).
  Both follow from the paddle's velocity profile S(z) projected onto the progressive mode
  cosh k(d + z): H = sinh(kd) int S(z) cosh k(d+z) dz / int cosh^2 k(d+z) dz over -d <= z <= 0
  (S(z) = S for the piston, S (1 + z / d) for the flap). Limits: piston kd (shallow) to 2 (deep),
  flap kd / 2 to 2.

Measurement (from particle positions; pure NumPy):

- `surface_elevations`: the free surface at gauges, the water height that
  sphcore.validation.gauge_heights measures (the highest particle within a spacing of the gauge
  on the slab's mid-plane, plus half a spacing) less the still depth.
- `first_harmonic`: the amplitude and phase of a gauge's series at the wave maker's known period,
  by least squares on a mean, a linear drift and the first `harmonics` harmonics. The wave height
  the validation uses is twice that amplitude (`wave_height`), not the mean crest-to-trough height
  of the zero-up-crossing waves (`zero_crossing_height`, kept as the engineer's cross-check): linear
  theory predicts the first harmonic, and a paddle's waves also carry bound and free second
  harmonics (Madsen 1971) whose phase drifts along the flume and moves crests and troughs; the fit
  ignores them, the set-down and a slow drift, and particle noise averages out in it where the
  crest-to-trough height takes the noise's extremes (biased high).
- `wavelength`: from the first harmonic's phase at two or more gauges: the phase of a wave moving in
  +x grows as k x; unwrapped in gauge order (consecutive gauges less than half a wavelength apart),
  its least-squares slope is k, and L = 2 pi / k.
- `steady_window`: when the steady waves are at a gauge: after the ramp and the front's travel at
  the group velocity, plus a margin, and before anything reflected from the beach's toe could be
  back (travelling at sqrt(g d), the fastest linear water wave, both ways). A sloping beach short
  enough for a flume reflects the long waves (its Iribarren number tan(slope) / sqrt(H / L0) is
  large), so the measurement ends before its reflection arrives rather than trusting its absorption.

The flume (`flume_layout`, `flume_scene`, `run_flume`): the built-in scene wave_flume's slab, a
piston or a flap at one end, a 1:5 beach at the other, sized for a kd so that every gauge has
`window_periods` steady periods before any reflection (its docstring says how).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

G = 9.81  # m/s^2, the scenes' gravity


# --- theory --------------------------------------------------------------------------------------


def _kd_of(y: np.ndarray) -> np.ndarray:
    """x with x tanh x = y (y > 0), to rounding: safeguarded Newton from Fenton & McKee's start."""
    lo = np.maximum(y, np.sqrt(y))
    hi = lo + 1.0
    x = np.clip(y / np.tanh(y**0.75) ** (2.0 / 3.0), lo, hi)
    for _ in range(50):
        t = np.tanh(x)
        f = x * t - y
        lo, hi = np.where(f < 0, x, lo), np.where(f > 0, x, hi)
        step = f / (t + x * (1.0 - t * t))  # d(x tanh x)/dx = tanh x + x sech^2 x
        new = x - step
        new = np.where((new < lo) | (new > hi), 0.5 * (lo + hi), new)  # Newton left the bracket
        if np.all(np.abs(new - x) <= 4e-16 * np.abs(x)):
            return new
        x = new
    return x


def _positive(name: str, value) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(a) & (a > 0)):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return a


def _out(a: np.ndarray):
    return float(a) if a.ndim == 0 else a


def wavenumber(omega, depth, g: float = G):
    """k [1/m] with omega^2 = g k tanh(k d), for angular frequencies omega [rad/s] > 0 and depths
    d [m] > 0 (scalars or arrays that broadcast)."""
    omega, depth = _positive("omega", omega), _positive("depth", depth)
    return _out(_kd_of(omega**2 * depth / g) / depth)


def angular_frequency(k, depth, g: float = G):
    """omega [rad/s] = sqrt(g k tanh(k d)), for wavenumbers k [1/m] > 0."""
    k, depth = _positive("k", k), _positive("depth", depth)
    return _out(np.sqrt(g * k * np.tanh(k * depth)))


def period(kd, depth, g: float = G):
    """The period [s] of the wave of relative depth kd on water `depth` [m] deep."""
    kd = _positive("kd", kd)
    return _out(2 * np.pi / np.asarray(angular_frequency(kd / depth, depth, g)))


def group_velocity(k, depth, g: float = G):
    """c_g [m/s] = (c / 2) (1 + 2 k d / sinh 2 k d), c = omega / k."""
    k, depth = _positive("k", k), _positive("depth", depth)
    c = np.sqrt(g * np.tanh(k * depth) / k)
    two = 2 * k * depth
    # 2kd / sinh 2kd -> 1 as kd -> 0 (exp(-2kd) form: no overflow for deep water)
    ratio = np.where(two < 1e-8, 1.0, 2 * two * np.exp(-two) / -np.expm1(-2 * two))
    return _out(0.5 * c * (1 + ratio))


def piston_height_to_stroke(kd):
    """Biesel's piston transfer function H / S = 2 (cosh 2kd - 1) / (sinh 2kd + 2kd)."""
    x = _positive("kd", kd)
    # times 2 e^(-2kd) above and below, with E = e^(-2kd): 2 (1 - E)^2 / (1 - E^2 + 4 kd E), the
    # differences by expm1: exact to rounding from kd -> 0 to deep water (no overflow)
    one_less = -np.expm1(-2 * x)  # 1 - E
    return _out(2 * one_less**2 / (-np.expm1(-4 * x) + 4 * x * np.exp(-2 * x)))


def flap_height_to_stroke(kd):
    """Biesel's transfer function of a flap hinged at the bed,
    H / S = 4 sinh kd (1 - cosh kd + kd sinh kd) / (kd (sinh 2kd + 2kd))."""
    x = _positive("kd", kd)
    # with e = e^(-kd): e sinh kd = (1 - e^2) / 2; e (1 - cosh kd + kd sinh kd) = -(1 - e)^2 / 2 +
    # kd (1 - e^2) / 2 (its two terms, each ~ kd^2 for small kd, cancel only by half); e^2 (sinh 2kd
    # + 2kd) = (1 - e^4) / 2 + 2 kd e^2. The differences by expm1, so that no term overflows or
    # cancels from kd -> 0 to deep water.
    sinh_e = -0.5 * np.expm1(-2 * x)
    inner = -0.5 * np.expm1(-x) ** 2 + x * sinh_e
    below = x * (-0.5 * np.expm1(-4 * x) + 2 * x * np.exp(-2 * x))
    return _out(4 * sinh_e * inner / below)


HEIGHT_TO_STROKE = {"piston": piston_height_to_stroke, "flap": flap_height_to_stroke}


# --- measurement -----------------------------------------------------------------------------------


def surface_elevations(positions, spacing: float, gauges_x, mid_z: float, depth: float,
                       floor: float = 0.0) -> np.ndarray:
    """The free surface's elevation above the still level `depth` [m] at each gauge x (float64, in
    the gauges' order): sphcore.validation.gauge_heights on the slab's mid-plane z = mid_z."""
    from .validation import gauge_heights

    names = {f"x{i}": float(x) for i, x in enumerate(np.asarray(gauges_x, dtype=np.float64).ravel())}
    h = gauge_heights(positions, spacing, mid_z, floor, gauges=names)
    return np.array([h[n] for n in names]) - depth


def _series(times, signal) -> tuple[np.ndarray, np.ndarray]:
    t, q = np.asarray(times, dtype=np.float64), np.asarray(signal, dtype=np.float64)
    if t.ndim != 1 or t.shape != q.shape or len(t) < 2:
        raise ValueError(f"times and signal must be 1-D of one length >= 2, got shapes {t.shape} and {q.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise ValueError("times and signal must be finite")
    return t, q


def first_harmonic(times, signal, period: float, harmonics: int = 3) -> tuple[float, float]:
    """(a, phi): the first harmonic a cos(omega t - phi) of a sampled series at the known period
    (omega = 2 pi / period), by least squares on 1, t - t_mid (a slow drift), and cos(n omega t),
    sin(n omega t) for n = 1..harmonics. Over whole periods the columns are orthogonal, so the
    other harmonics and the drift leave a and phi alone; the fit needs at least a period and more
    samples than columns (at least 2 harmonics + 1 a period, Nyquist)."""
    t, q = _series(times, signal)
    period = float(_positive("period", period))
    if not (isinstance(harmonics, int) and harmonics >= 1):
        raise ValueError(f"harmonics must be an integer >= 1, got {harmonics!r}")
    span = t[-1] - t[0]
    if span < period * (1 - 1e-9):
        raise ValueError(f"first_harmonic: the series spans {span:g} s, less than a period ({period:g} s)")
    columns = 2 + 2 * harmonics
    if len(t) < columns + 1 or np.max(np.diff(t)) >= period / (2 * harmonics):
        raise ValueError(f"first_harmonic: {len(t)} samples, at most {np.max(np.diff(t)):g} s apart, do not resolve "
                         f"{harmonics} harmonics of a {period:g} s period (need samples < {period / (2 * harmonics):g} s apart)")
    w = 2 * np.pi / period
    design = [np.ones_like(t), t - 0.5 * (t[0] + t[-1])]
    for n in range(1, harmonics + 1):
        design += [np.cos(n * w * t), np.sin(n * w * t)]
    coef = np.linalg.lstsq(np.stack(design, axis=1), q, rcond=None)[0]
    c, s = coef[2], coef[3]  # a cos(wt - phi) = a cos phi cos wt + a sin phi sin wt
    return float(math.hypot(c, s)), float(math.atan2(s, c))


def wave_height(times, signal, period: float, harmonics: int = 3) -> float:
    """H [m]: twice the first harmonic's amplitude (first_harmonic)."""
    return 2 * first_harmonic(times, signal, period, harmonics)[0]


def zero_crossing_height(times, signal) -> float:
    """The mean crest-to-trough height [m] of the zero-up-crossing waves of a series about its mean:
    between consecutive up-crossings, its largest less its smallest sample. An up-crossing counts
    only once the series has been below -delta since the last (hysteresis, delta a quarter of the
    amplitude sqrt(2) rms), so that noise about the zero makes no short waves; the noise must stay
    below about delta. NaN with fewer than two up-crossings (no whole wave)."""
    t, q = _series(times, signal)
    q = q - q.mean()
    delta = 0.25 * math.sqrt(2.0) * float(np.sqrt(np.mean(q * q)))
    ups, armed = [], False
    for i in range(1, len(q)):
        armed = armed or q[i] < -delta
        if armed and q[i] >= 0 > q[i - 1]:
            ups.append(i)
            armed = False
    heights = [q[a:b].max() - q[a:b].min() for a, b in zip(ups[:-1], ups[1:])]
    return float(np.mean(heights)) if heights else math.nan


def wavelength(gauges_x, phases) -> float:
    """L [m] from the first harmonic's phases [rad] (first_harmonic's phi: a cos(omega t - phi)) at
    gauges x [m] along the flume: 2 pi over the least-squares slope of the phase unwrapped in x order.
    Consecutive gauges must be less than half a wavelength apart: the phases alone cannot tell a
    difference of phi from one of phi + 2 pi, so gauges farther apart measure a wrong length (or none:
    a ValueError where the unwrapped phase falls along +x, as it does for a wave moving towards -x)."""
    x, p = np.asarray(gauges_x, dtype=np.float64).ravel(), np.asarray(phases, dtype=np.float64).ravel()
    if x.shape != p.shape or len(x) < 2 or not (np.all(np.isfinite(x)) and np.all(np.isfinite(p))):
        raise ValueError(f"wavelength: need finite gauge positions and phases, two or more of each, got {x.shape} and {p.shape}")
    order = np.argsort(x)
    x, p = x[order], np.unwrap(p[order])
    if np.ptp(x) <= 0:
        raise ValueError("wavelength: the gauges must stand at two or more places")
    slope = np.polyfit(x, p, 1)[0]
    if not slope > 0:
        raise ValueError(f"wavelength: the phase does not grow along +x (slope {slope:g} rad/m): no wave moving "
                         f"towards +x past these gauges")
    return float(2 * np.pi / slope)


def steady_window(x, paddle_x: float, beach_toe: float, depth: float, wave_period: float, ramp: float,
                  margin_periods: float = 1.0, g: float = G) -> tuple[float, float]:
    """(t0, t1) [s]: when the steady waves are at a gauge at x, for a paddle whose face is at
    paddle_x, started at t = 0 with its amplitude ramped up over `ramp` seconds: t0 = ramp + the
    front's travel (x - paddle_x) / c_g + margin_periods periods; t1 = the earliest a reflection
    from the beach's toe can be back, (2 beach_toe - paddle_x - x) / sqrt(g d) (no linear water
    wave outruns sqrt(g d)). t1 <= t0: no steady window there."""
    k = wavenumber(2 * np.pi / wave_period, depth, g)
    t0 = ramp + (x - paddle_x) / group_velocity(k, depth, g) + margin_periods * wave_period
    t1 = (2 * beach_toe - paddle_x - x) / math.sqrt(g * depth)
    return float(t0), float(t1)


# --- the flume -------------------------------------------------------------------------------------

BEACH_SLOPE = 5.0  # the beach rises 1 in 5
SLAB_SPACINGS = 5  # the slab's thickness in z: its middle layer lies 2.5 spacings (> h) from both side walls
FLUME_HEIGHT = 1.5  # the box's height, in depths (the paddle and the beach reach it)


@dataclass(frozen=True)
class Flume:
    """One flume run's layout (flume_layout): lengths [m], times [s]. x runs along the flume from
    the paddle's end wall, y is up, z across the slab."""
    maker: str
    kd: float
    depth: float
    spacing: float
    period: float
    stroke: float
    ramp: float
    paddle: tuple[float, float]  # the paddle's back and front faces in x at rest
    beach_toe: float
    length: float
    gauges: tuple[float, ...]
    height_gauges: tuple[float, ...]  # the gauges between 2 and 3 depths from the paddle
    windows: tuple[tuple[float, float], ...]  # each gauge's steady window [t0, t0 + window_periods T]
    duration: float
    sample: float
    changes: dict = field(default_factory=dict, compare=False)  # further scene fields

    @property
    def wavelength(self) -> float:
        return 2 * np.pi * self.depth / self.kd

    @property
    def wave_height(self) -> float:
        """Biesel's H for this stroke."""
        return HEIGHT_TO_STROKE[self.maker](self.kd) * self.stroke

    @property
    def width(self) -> float:
        return SLAB_SPACINGS * self.spacing


def flume_layout(kd: float, maker: str = "piston", particles_per_depth: int = 20, depth: float = 0.2,
                 relative_height: float = 0.1, steepness: float = 0.03, ramp_periods: float = 2.0,
                 window_periods: int = 4, samples_per_period: int = 20, **changes) -> Flume:
    """The flume for relative depth kd: water `depth` deep at `particles_per_depth` particles over
    it, the wave maker ("piston" or "flap") driven at the period of kd with the stroke that Biesel's
    H / S gives H = min(relative_height d, steepness L) (linear waves: H / d and H / L small), its
    amplitude ramped up over ramp_periods periods. Gauges from 2 depths in front of the paddle
    (clear of its evanescent modes, exp(-pi x / d) < 0.2%) every min(d / 2, L / 8), to 2 d plus half
    a wavelength (at least 3 d); the beach's toe as far as it must be for each gauge to see
    window_periods steady periods (steady_window, a period's margin) before a reflection could be
    back; then a 1:5 beach up to the box's top, 1.5 d. `changes`: further scene fields."""
    if maker not in HEIGHT_TO_STROKE:
        raise ValueError(f"maker must be one of {', '.join(HEIGHT_TO_STROKE)}, got {maker!r}")
    kd = float(_positive("kd", kd))
    n = int(particles_per_depth)
    if n < 4 or n != particles_per_depth:
        raise ValueError(f"particles_per_depth must be an integer >= 4, got {particles_per_depth!r}")
    if not (isinstance(window_periods, int) and window_periods >= 1):
        raise ValueError(f"window_periods must be an integer >= 1, got {window_periods!r}")
    d = float(_positive("depth", depth))
    sp = d / n
    h = 2 * sp
    T = float(period(kd, d))
    L = 2 * np.pi * d / kd
    H = min(relative_height * d, steepness * L)
    stroke = H / HEIGHT_TO_STROKE[maker](kd)
    top = FLUME_HEIGHT * d
    # room behind the paddle for its back stroke (a flap's top, at `top`, swings top / d times its
    # stroke at the still level) and a smoothing radius, in whole spacings
    back_swing = stroke / 2 if maker == "piston" else stroke * top / (2 * d)
    back = sp * math.ceil((back_swing + h) / sp)
    front = back + sp * math.ceil(h / sp)  # a paddle h thick
    step = min(d / 2, L / 8)
    reach = 2 * d + max(L / 2, d)
    gauges = front + 2 * d + step * np.arange(int(math.floor((reach - 2 * d) / step + 1e-9)) + 1)
    ramp = ramp_periods * T
    cg = float(group_velocity(kd / d, d))
    c_max = math.sqrt(G * d)
    # the toe with t1 >= t0 + window_periods T at every gauge (the farthest decides)
    need = ramp + (gauges - front) / cg + (1 + window_periods) * T
    toe = float(np.max((c_max * need + front + gauges) / 2))
    toe = sp * math.ceil(toe / sp)
    length = toe + BEACH_SLOPE * top
    windows = []
    for x in gauges:
        t0, t1 = steady_window(x, front, toe, d, T, ramp)
        windows.append((t0, t0 + window_periods * T))
        assert t1 >= windows[-1][1] - 1e-9  # the toe was placed for this
    return Flume(maker=maker, kd=kd, depth=d, spacing=sp, period=T, stroke=float(stroke), ramp=float(ramp),
                 paddle=(back, front), beach_toe=toe, length=float(length), gauges=tuple(float(x) for x in gauges),
                 height_gauges=tuple(float(x) for x in gauges if x - front <= 3 * d + 1e-9),
                 windows=tuple(windows), duration=float(max(w[1] for w in windows)), sample=T / samples_per_period,
                 changes=dict(changes))


def beach_mesh() -> str:
    """The path of the unit wedge the flume's beach (and the water over it) is made of:
    sphcore/scenes/meshes/beach.stl, x and z in [0, 1], rising from y = 0 at x = 0 to y = 1 at x = 1."""
    from importlib import resources

    return str(resources.files("sphcore") / "scenes" / "meshes" / "beach.stl")


def flume_tables(f: Flume, rest_density: float = 1000.0) -> dict:
    """The scene fields of a Flume that differ from the wave_flume scene's: the box, the blocks (the
    water up to the beach and the wedge of it over the beach, on one lattice), the paddle with its
    motion, and the beach (mesh obstacles, placed as in the scene file)."""
    d, sp, w = f.depth, f.spacing, f.width
    top = FLUME_HEIGHT * d
    n = round(d / sp)
    # the water over the beach: the wedge turned 180 degrees about z (x -> -x, y -> -y), its sloping
    # face shifted back from the beach's by `gap` whole spacings, so that its particles keep half a
    # spacing from the beach (gap sin(slope) >= spacing / 2) and stay on the lattice of the block
    # before it, which ends where it starts
    gap = sp * math.ceil(0.5 * math.hypot(1.0, BEACH_SLOPE))
    start = f.paddle[1]
    count_x = round((f.beach_toe - gap - start) / sp)
    mesh = beach_mesh()
    blocks = [dict(min=[start + 0.5 * sp, 0.5 * sp, 0.5 * sp], count=[count_x, n, SLAB_SPACINGS], spacing=sp),
              dict(shape="mesh", mesh=mesh, spacing=sp, scale=[BEACH_SLOPE * d, d, w], rotation=[0.0, 0.0, 180.0],
                   translation=[f.beach_toe - gap + BEACH_SLOPE * d, d, 0.0])]
    back, front = f.paddle
    if f.maker == "piston":
        motion = dict(kind="sinusoid", axis=[1.0, 0.0, 0.0], amplitude=f.stroke / 2, period=f.period, ramp=f.ramp)
    else:  # hinged at the bed on its wet face; the angle that moves the still level's point by S / 2
        motion = dict(kind="rotation", axis=[0.0, 0.0, 1.0], pivot=[front, 0.0, 0.5 * w],
                      amplitude=math.degrees(math.asin(f.stroke / (2 * d))), period=f.period, ramp=f.ramp)
    paddle = dict(shape="box", min=[back, 0.0, 0.0], max=[front, top, w], motion=motion)
    beach = dict(shape="mesh", mesh=mesh, scale=[BEACH_SLOPE * top, top, w], rotation=[0.0, 0.0, 0.0],
                 translation=[f.beach_toe, 0.0, 0.0])
    h = 2 * sp
    fields = dict(box_min=[0.0, 0.0, 0.0], box_max=[f.length, top, w], smoothing_radius=h,
                  particle_mass=rest_density * sp**3, block=blocks, obstacle=[paddle, beach],
                  # the sound speed 10 sqrt(g d) (Monaghan 1994): density errors near 1%
                  gas_constant=100 * G * d)
    fields.update(f.changes)
    return fields


def flume_scene(f: Flume):
    """The built-in scene wave_flume laid out as `f` (its fluid and method; flume_tables' geometry)."""
    from .scene import load_scene

    base = load_scene("wave_flume")
    return base.replace(**flume_tables(f, base.rest_density))


def measure(f: Flume, times, elevations) -> dict:
    """A run's waves against theory: elevations (n_times, n_gauges) at f.gauges sampled at `times`;
    per gauge the first harmonic over its steady window; H (the mean over the height gauges), its
    spread (the largest difference from it), the zero-up-crossing height (mean over the height
    gauges), L from all gauges' phases, and Biesel's H and the dispersion relation's L."""
    t = np.asarray(times, dtype=np.float64)
    eta = np.asarray(elevations, dtype=np.float64)
    if eta.shape != (len(t), len(f.gauges)):
        raise ValueError(f"measure: elevations must be (times, gauges) = ({len(t)}, {len(f.gauges)}), got {eta.shape}")
    amplitude, phase, crossing = [], [], []
    for j, (t0, t1) in enumerate(f.windows):
        use = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
        a, p = first_harmonic(t[use], eta[use, j], f.period)
        amplitude.append(a)
        phase.append(p)
        crossing.append(zero_crossing_height(t[use], eta[use, j]))
    amplitude = np.array(amplitude)
    at = np.isin(f.gauges, f.height_gauges)
    height = float(2 * amplitude[at].mean())
    return {"H": height, "H_spread": float(np.abs(2 * amplitude[at] - height).max()),
            "H_zero_crossing": float(np.mean(np.array(crossing)[at])), "L": wavelength(f.gauges, phase),
            "H_theory": f.wave_height, "L_theory": f.wavelength, "heights": 2 * amplitude, "phases": np.array(phase)}


def run_flume(f: Flume, backend: str = "auto") -> dict:
    """Runs the flume for f.duration, sampling the gauges every f.sample seconds: measure()'s
    results, with the run's particles, steps, wall time [s], ms a step, wall seconds a wave period,
    backend, and the sampled series."""
    import time

    from .solver import Solver

    scene = flume_scene(f)
    sim = Solver(scene, backend=backend)
    mid_z = 0.5 * f.width
    times, series = [0.0], [surface_elevations(sim.positions, f.spacing, f.gauges, mid_z, f.depth)]
    wall = 0.0
    while sim.time < f.duration - 1e-9:
        start = time.perf_counter()
        sim.advance(min(f.sample, f.duration - sim.time))
        wall += time.perf_counter() - start
        times.append(sim.time)
        series.append(surface_elevations(sim.positions, f.spacing, f.gauges, mid_z, f.depth))
    out = measure(f, times, np.array(series))
    out.update(particles=sim.n_particles, steps=sim.steps, wall_s=wall, ms_per_step=1e3 * wall / max(sim.steps, 1),
               wall_s_per_period=wall * f.period / sim.time, backend=sim.backend, times=np.array(times),
               elevations=np.array(series))
    return out
