"""Wave-maker theory and measurement (sphcore.waves) against independent references: the dispersion
relation's deep and shallow limits, Hunt's (1979) explicit approximation and a tabulated value;
Biesel's transfer functions against their limits and against the plane wave maker's projection
integrated numerically; the measurements on synthetic gauge series of known height and length
(noise, a second harmonic, a ramped start); the flume's layout; the wave_flume scene file (its
paddle's motion and its beach read apart and checked; its run is tests/test_wave_maker.py)."""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import trimesh

import sphcore
from sphcore import geometry, waves as W
from sphcore.scene import _from_mapping

G = 9.81
SCENES = Path(sphcore.__file__).parent / "scenes"
FLUME_FILE = SCENES / "wave_flume.toml"


# --- the dispersion relation ---------------------------------------------------------------------


def test_wavenumber_solves_the_dispersion_relation_over_every_depth():
    omega = np.geomspace(1e-3, 1e3, 61)[:, None]
    depth = np.array([1e-3, 0.2, 5.0, 4000.0])[None, :]
    k = W.wavenumber(omega, depth)
    assert k.shape == (61, 4)
    np.testing.assert_allclose(G * k * np.tanh(k * depth), np.broadcast_to(omega**2, k.shape), rtol=1e-13)
    assert W.angular_frequency(W.wavenumber(3.0, 0.2), 0.2) == pytest.approx(3.0, rel=1e-14)


def test_wavenumber_in_deep_water_is_omega_squared_over_g():
    # kd >= 10: tanh kd = 1 - 4e-9
    for omega in (10.0, 30.0):
        k = W.wavenumber(omega, 10.0)
        assert k * 10.0 > 10 and k == pytest.approx(omega**2 / G, rel=1e-8)


def test_wavenumber_in_shallow_water_is_omega_over_the_long_wave_speed():
    # y = omega^2 d / g = x tanh x = x^2 (1 - x^2 / 3 + ...): x = sqrt(y) (1 + y / 6 + O(y^2))
    d = 0.1
    for y in (1e-6, 1e-4):
        omega = math.sqrt(y * G / d)
        assert W.wavenumber(omega, d) * d == pytest.approx(math.sqrt(y) * (1 + y / 6), rel=3 * y * y)
        assert W.wavenumber(omega, d) == pytest.approx(omega / math.sqrt(G * d), rel=0.2 * y)


def test_wavenumber_against_hunts_explicit_approximation_and_a_tabulated_value():
    # Hunt (1979), J. Waterway Port Coastal Ocean Div. ASCE 105: (kd)^2 = y^2 + y / (1 + sum d_n y^n),
    # within 0.2% for every depth
    d_n = (0.6666666667, 0.3555555556, 0.1608465608, 0.0632098765, 0.0217540484, 0.0065407983)
    for y in np.geomspace(1e-3, 30, 40):
        hunt = math.sqrt(y * y + y / (1 + sum(c * y ** (n + 1) for n, c in enumerate(d_n))))
        assert W.wavenumber(math.sqrt(y * G), 1.0) == pytest.approx(hunt, rel=2e-3)
    # the linear wave tables (d / L against d / L0, L0 = g T^2 / 2 pi): d / L0 = 0.1 gives d / L = 0.1410
    T, d = 8.0, 0.1 * G * 64 / (2 * math.pi)
    assert d * W.wavenumber(2 * math.pi / T, d) / (2 * math.pi) == pytest.approx(0.1410, abs=5e-5)


def test_period_is_the_inverse_of_the_wavenumber():
    for kd in (0.05, 0.5, 1.2, 2.5, 20.0):
        T = W.period(kd, 0.2)
        assert W.wavenumber(2 * math.pi / T, 0.2) * 0.2 == pytest.approx(kd, rel=1e-12)


def test_group_velocity_is_d_omega_dk_with_its_limits():
    d = 0.2
    for k in (0.5, 5.0, 12.5, 60.0):
        dk = 1e-5 * k
        numeric = (W.angular_frequency(k + dk, d) - W.angular_frequency(k - dk, d)) / (2 * dk)
        assert W.group_velocity(k, d) == pytest.approx(numeric, rel=1e-8)
    assert W.group_velocity(1e-4, d) == pytest.approx(math.sqrt(G * d), rel=1e-7)  # shallow: non-dispersive
    k = 500.0  # deep: half the phase speed
    assert W.group_velocity(k, d) == pytest.approx(0.5 * math.sqrt(G / k), rel=1e-12)


def test_bad_inputs_name_what_is_wrong():
    with pytest.raises(ValueError, match="omega must be finite and > 0"):
        W.wavenumber(0.0, 1.0)
    with pytest.raises(ValueError, match="depth must be finite and > 0"):
        W.wavenumber(1.0, [1.0, -1.0])
    with pytest.raises(ValueError, match="kd must be finite and > 0"):
        W.piston_height_to_stroke(float("nan"))


# --- Biesel's transfer functions -----------------------------------------------------------------


def test_piston_transfer_function_limits():
    # shallow: 2 (cosh 2x - 1) / (sinh 2x + 2x) = 2 (2x^2) / (4x) (1 + O(x^2)) = x; deep: 2
    for x in (1e-6, 1e-3):
        assert W.piston_height_to_stroke(x) == pytest.approx(x, rel=x)
    assert W.piston_height_to_stroke(30.0) == pytest.approx(2.0, rel=1e-12)
    assert W.piston_height_to_stroke(1e3) == 2.0  # no overflow


def test_flap_transfer_function_limits():
    # shallow: 4 x (x^2 / 2) / (x 4x) = x / 2; deep: 4 (e^x / 2) (x - 1) (e^x / 2) / (x e^2x / 2) = 2 (1 - 1 / x)
    for x in (1e-6, 1e-3):
        assert W.flap_height_to_stroke(x) == pytest.approx(x / 2, rel=x)
    for x in (20.0, 1e3):
        assert W.flap_height_to_stroke(x) == pytest.approx(2 * (1 - 1 / x), rel=1e-8)


@pytest.mark.parametrize("maker, profile", [("piston", lambda z, d: np.ones_like(z)),
                                            ("flap", lambda z, d: 1 + z / d)])
def test_transfer_functions_are_the_plane_wave_makers_projection(maker, profile):
    """Linear wave-maker theory (Dean & Dalrymple 1991 sec. 6.2): a paddle moving as S(z)/2 sin(omega t)
    radiates the progressive mode A cosh k(d+z) whose share of the paddle's velocity is its projection
    (the evanescent modes are orthogonal to it over the depth), and eta = (omega / g) A cosh kd:
    H / S = sinh kd int S(z) cosh k(d+z) dz / int cosh^2 k(d+z) dz, integrated here numerically."""
    d = 0.2
    z = np.linspace(-d, 0.0, 200001)
    for kd in (0.1, 0.5, 1.2, 2.5, 6.0):
        k = kd / d
        mode = np.cosh(k * (d + z))
        ratio = math.sinh(kd) * np.trapezoid(profile(z, d) * mode, z) / np.trapezoid(mode * mode, z)
        assert W.HEIGHT_TO_STROKE[maker](kd) == pytest.approx(ratio, rel=1e-8)


def test_a_flap_makes_lower_waves_than_a_piston_of_its_stroke():
    kd = np.geomspace(1e-3, 1e3, 200)
    assert np.all(W.flap_height_to_stroke(kd) < W.piston_height_to_stroke(kd))


# --- measurement on synthetic series -------------------------------------------------------------


def test_first_harmonic_of_a_wave_with_a_second_harmonic_drift_and_noise():
    rng = np.random.default_rng(4)
    T, a, phi = 0.9, 0.01, 2.1
    t = np.arange(0.0, 3.3 * T, T / 40)  # not whole periods
    w = 2 * math.pi / T
    q = (a * np.cos(w * t - phi) + 0.3 * a * np.cos(2 * w * t + 0.4) + 0.002 + 0.001 * t
         + rng.normal(0.0, 0.1 * a, t.shape))
    amp, phase = W.first_harmonic(t, q, T)
    assert amp == pytest.approx(a, rel=0.03)
    assert phase == pytest.approx(phi, abs=0.03)
    assert W.wave_height(t, q, T) == pytest.approx(2 * amp)


def test_first_harmonic_refuses_what_it_cannot_resolve():
    t = np.linspace(0.0, 0.5, 100)
    with pytest.raises(ValueError, match="less than a period"):
        W.first_harmonic(t, np.sin(t), 1.0)
    t = np.arange(0.0, 3.0, 0.2)
    with pytest.raises(ValueError, match="do not resolve 3 harmonics"):
        W.first_harmonic(t, np.sin(t), 1.0)
    with pytest.raises(ValueError, match="1-D of one length"):
        W.first_harmonic(t, t[:-1], 1.0)


def test_zero_crossing_height_of_a_wave_with_a_second_harmonic_and_noise():
    rng = np.random.default_rng(5)
    T, H = 1.0, 0.02
    t = np.arange(0.0, 6 * T, T / 200)
    w = 2 * math.pi / T
    # a bound second harmonic in phase with the crest: crest a + a2, trough -a + a2, height 2 a
    q = 0.5 * H * np.cos(w * t) + 0.1 * H * np.cos(2 * w * t) + 0.05
    assert W.zero_crossing_height(t, q) == pytest.approx(H, rel=2e-3)
    # noise makes extra crossings near the zero (not counted) and widens crests and troughs (biased high)
    noisy = q + rng.normal(0.0, 0.02 * H, t.shape)
    assert H < W.zero_crossing_height(t, noisy) < 1.15 * H
    assert math.isnan(W.zero_crossing_height(t[:100], q[:100]))


def flume_series(x, t, H, L, T, x0=0.0, ramp=0.0, cg=None, second=0.0, noise=0.0, seed=0):
    """eta(x, t) of a wave of height H, length L, period T moving towards +x from x0, its amplitude
    ramped up (half a cosine over `ramp` s) as the paddle's is, the ramp arriving at the group velocity
    cg, with a free second harmonic of relative amplitude `second` (its own wavelength, L / 3 here)
    and white noise of `noise` H."""
    rng = np.random.default_rng(seed)
    x, t = np.asarray(x)[None, :], np.asarray(t)[:, None]
    w, k = 2 * math.pi / T, 2 * math.pi / L
    since = t - (x - x0) / cg if cg else t
    envelope = np.where(since <= 0, 0.0, np.where(since >= ramp, 1.0, 0.5 * (1 - np.cos(math.pi * since / max(ramp, 1e-300)))))
    eta = envelope * 0.5 * H * (np.cos(k * x - w * t) + second * np.cos(3 * k * x - 2 * w * t + 1.0))
    return eta + rng.normal(0.0, noise * H, eta.shape)


def test_wavelength_from_the_phases_at_gauges():
    T, L, H = 0.9, 1.05, 0.02
    x = 0.45 + 0.12 * np.arange(6)
    t = np.arange(2.0, 2.0 + 4 * T, T / 20)
    eta = flume_series(x, t, H, L, T, second=0.2, noise=0.05, seed=1)
    phases = [W.first_harmonic(t, eta[:, j], T)[1] for j in range(len(x))]
    assert W.wavelength(x, phases) == pytest.approx(L, rel=0.01)
    assert W.wavelength(x[::-1], phases[::-1]) == pytest.approx(L, rel=0.01)  # any order of gauges
    # a wave moving towards -x; and two gauges more than L / 2 apart, whose phase difference k dx = 3.6
    # rad unwraps to 3.6 - 2 pi
    with pytest.raises(ValueError, match="does not grow along \\+x"):
        W.wavelength(x, -np.array(phases))
    with pytest.raises(ValueError, match="does not grow along \\+x"):
        W.wavelength(x[[0, 5]], [phases[0], phases[5]])
    with pytest.raises(ValueError, match="two or more"):
        W.wavelength(x[:1], phases[:1])


def test_the_steady_window_leaves_the_ramp_out_and_so_recovers_the_height():
    """A wave train started by a ramp: measured over steady_window it has its height; measured from
    the moment the front passes, the ramp's smaller waves pull the fit's height down."""
    d, T, ramp = 0.2, 0.9, 1.8
    k = W.wavenumber(2 * math.pi / T, d)
    L, cg, H = 2 * math.pi / k, W.group_velocity(k, d), 0.02
    x = 0.5
    t = np.arange(0.0, 10.0, T / 20)
    eta = flume_series([x], t, H, L, T, ramp=ramp, cg=cg, second=0.15, noise=0.05, seed=2)[:, 0]
    t0, t1 = W.steady_window(x, 0.0, beach_toe=6.0, depth=d, wave_period=T, ramp=ramp)
    assert t0 == pytest.approx(ramp + x / cg + T) and t1 == pytest.approx((12.0 - x) / math.sqrt(G * d))
    use = (t >= t0) & (t <= t0 + 4 * T)
    assert W.wave_height(t[use], eta[use], T) == pytest.approx(H, rel=0.02)
    early = (t >= x / cg) & (t <= x / cg + 4 * T)
    assert W.wave_height(t[early], eta[early], T) < 0.9 * H


def test_surface_elevations_are_the_water_columns_above_the_still_level():
    sp, mid_z, depth = 0.01, 0.025, 0.2
    gauges = [0.5, 0.8, 1.1]
    cols = []
    for gx, n in zip(gauges, (21, 19, 20)):  # 0.21, 0.19 and 0.20 m of water
        cols += [(gx + 0.3 * sp, (j + 0.5) * sp, mid_z) for j in range(n)]
    cols += [(0.8, (j + 0.5) * sp, mid_z + 2 * sp) for j in range(30)]  # off the mid-plane: not seen
    np.testing.assert_allclose(W.surface_elevations(np.array(cols), sp, gauges, mid_z, depth), [0.01, -0.01, 0.0],
                               atol=1e-12)


# --- the flume -----------------------------------------------------------------------------------

CASES = [(kd, maker) for kd in (0.5, 1.2, 2.5) for maker in ("piston", "flap")]


@pytest.mark.parametrize("kd, maker", CASES)
def test_the_flume_layout_gives_every_gauge_steady_waves_before_any_reflection(kd, maker):
    f = W.flume_layout(kd, maker)
    d, L, T = f.depth, f.wavelength, f.period
    assert f.spacing == pytest.approx(d / 20) and W.wavenumber(2 * math.pi / T, d) * d == pytest.approx(kd)
    # linear waves, and the stroke Biesel asks for them
    assert f.wave_height <= 0.1 * d + 1e-12 and f.wave_height <= 0.03 * L + 1e-12
    assert f.wave_height == pytest.approx(min(0.1 * d, 0.03 * L))
    # the paddle's back stroke keeps h from the end wall (a flap's top swings top / d times as far)
    swing = f.stroke / 2 if maker == "piston" else f.stroke / 2 * 1.5
    assert f.paddle[0] - swing >= 2 * f.spacing - 1e-12
    x = np.asarray(f.gauges) - f.paddle[1]
    assert x.min() == pytest.approx(2 * d) and x.max() >= 2 * d + max(L / 2, d) - min(d / 2, L / 8) - 1e-9
    assert np.all(np.diff(x) < L / 2)
    assert set(f.height_gauges) == {g for g in f.gauges if g - f.paddle[1] <= 3 * d + 1e-9} and len(f.height_gauges) >= 3
    # each window: window_periods whole periods, after the ramp has passed at c_g, before sqrt(g d) brings a reflection
    cg = W.group_velocity(2 * math.pi / L, d)
    for g, (t0, t1) in zip(f.gauges, f.windows):
        assert t1 - t0 == pytest.approx(4 * T)
        assert t0 >= f.ramp + (g - f.paddle[1]) / cg
        assert t1 <= (2 * f.beach_toe - f.paddle[1] - g) / math.sqrt(G * d) + 1e-9
    assert f.duration == pytest.approx(max(w[1] for w in f.windows)) and f.length > f.beach_toe


def test_measure_recovers_a_flumes_synthetic_waves():
    f = W.flume_layout(1.2, "piston")
    k = 2 * math.pi / f.wavelength
    t = np.arange(0.0, f.duration + 1e-9, f.sample)
    eta = flume_series(np.array(f.gauges) - f.paddle[1], t, f.wave_height, f.wavelength, f.period, ramp=f.ramp,
                       cg=W.group_velocity(k, f.depth), second=0.15, noise=0.05, seed=3)
    m = W.measure(f, t, eta)
    assert m["H"] == pytest.approx(m["H_theory"], rel=0.02) and m["L"] == pytest.approx(m["L_theory"], rel=0.01)
    assert m["H_theory"] == f.wave_height and m["H_spread"] < 0.03 * m["H"]
    assert m["H_zero_crossing"] == pytest.approx(m["H"], rel=0.15)
    with pytest.raises(ValueError, match="elevations must be"):
        W.measure(f, t, eta[:, :2])


def test_flume_layout_refuses_bad_settings():
    with pytest.raises(ValueError, match="maker must be one of piston, flap"):
        W.flume_layout(1.0, "plunger")
    with pytest.raises(ValueError, match="particles_per_depth must be an integer >= 4"):
        W.flume_layout(1.0, particles_per_depth=3)
    with pytest.raises(ValueError, match="kd must be finite and > 0"):
        W.flume_layout(-1.0)


# --- the beach mesh and the wave_flume scene (as far as today's parser reads it) -----------------


def test_the_beach_mesh_is_the_closed_unit_wedge():
    mesh = trimesh.load(W.beach_mesh(), force="mesh")
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume == pytest.approx(0.5)
    np.testing.assert_allclose(mesh.bounds, [[0, 0, 0], [1, 1, 1]])
    inside = geometry.inside(np.array([[0.9, 0.1, 0.5], [0.1, 0.9, 0.5], [0.6, 0.55, 0.5]]), mesh.vertices, mesh.faces)
    assert inside.tolist() == [True, False, True]  # below the slope y = x, not above it


def without_motion(table: dict, folder: Path) -> tuple[dict, list[dict], list[dict]]:
    """A scene table as today's parser reads it: the mesh obstacles taken out (returned, their paths
    relative to `folder`), and the motion tables taken off the others (returned)."""
    table = dict(table)
    obstacles = table.pop("obstacle", [])
    meshes = [dict(o, mesh=str(folder / o["mesh"])) for o in obstacles if o["shape"] == "mesh"]
    motions = [o["motion"] for o in obstacles if "motion" in o]
    table["obstacle"] = [{k: v for k, v in o.items() if k != "motion"} for o in obstacles if o["shape"] != "mesh"]
    table["block"] = [dict(b, mesh=str(folder / b["mesh"])) if "mesh" in b else b for b in table.get("block", [])]
    return table, meshes, motions


def check_flume_geometry(scene, beaches, motions, spacing):
    """The fluid outside each beach and half a spacing or more from it; the paddle's motion as the
    scene schema has it; the paddle inside the box."""
    x, _ = scene.initial_state()
    for b in beaches:
        v, f = geometry.read_mesh(b["mesh"], "obstacle.mesh")
        placed = geometry.placed(v, b["scale"], b["rotation"], b["translation"])
        assert np.all(placed.min(axis=0) >= np.asarray(scene.box_min) - 1e-12)
        assert np.all(placed.max(axis=0) <= np.asarray(scene.box_max) + 1e-12)
        assert not geometry.inside(x, placed, f).any()
        # the slope's plane y = (x - toe) / s: every particle above it by half a spacing or more
        toe, s = b["translation"][0], b["scale"][0] / b["scale"][1]
        above = (x[:, 1] - (x[:, 0] - toe) / s) / math.hypot(1.0, 1.0 / s)
        assert above[x[:, 0] > toe].min() >= 0.5 * spacing - 1e-9
    (motion,) = motions
    keys = {"sinusoid": {"kind", "axis", "amplitude", "period", "ramp"},
            "rotation": {"kind", "axis", "pivot", "amplitude", "period", "ramp"}}
    assert set(motion) == keys[motion["kind"]]
    paddle = scene.obstacles[0]
    assert paddle.shape == "box" and paddle.max[0] <= x[:, 0].min() - 0.5 * spacing + 1e-9


def test_the_wave_flume_scene_file_reads_up_to_its_motion_and_beach():
    table, beaches, motions = without_motion(tomllib.loads(FLUME_FILE.read_text()), SCENES)
    scene = _from_mapping(table, where=str(FLUME_FILE))
    sp = scene.blocks[0].spacing
    assert scene.name == "wave_flume" and f"{scene.n_particles:,} particles" in scene.description
    assert scene.blocks[1].shape == "mesh" and scene.blocks[1].spacing == sp
    check_flume_geometry(scene, beaches, motions, sp)
    # the waves it makes: linear, resolved, with the kd and height its description gives
    depth = max(b.max[1] for b in scene.blocks) + 0.5 * sp
    (motion,) = motions
    k = W.wavenumber(2 * math.pi / motion["period"], depth)
    H = W.piston_height_to_stroke(k * depth) * 2 * motion["amplitude"]
    assert depth / sp >= 20 and scene.smoothing_radius == 2 * sp and scene.box_max[2] == 5 * sp
    assert H / depth < 0.11 and H * k / (2 * math.pi) < 0.03 and H / sp >= 2
    assert f"kd = {k * depth:.2f}" in scene.description and f"T = {motion['period']:g} s" in scene.description
    assert beaches[0]["translation"][0] > 3 * 2 * math.pi / k  # the beach a few wavelengths on
    assert scene.gas_constant == pytest.approx(100 * G * depth, rel=1e-3)  # c = 10 sqrt(g d)


@pytest.mark.parametrize("kd, maker", CASES)
def test_the_benchmarks_flumes_read_up_to_their_motion_and_beach(kd, maker):
    f = W.flume_layout(kd, maker)
    base, _, _ = without_motion(tomllib.loads(FLUME_FILE.read_text()), SCENES)
    tables = W.flume_tables(f)
    table, beaches, motions = without_motion(dict(base, **tables), Path("/"))
    scene = _from_mapping(table, where=f"flume kd={kd} {maker}")
    check_flume_geometry(scene, beaches, motions, f.spacing)
    (motion,) = motions
    if maker == "piston":
        assert 2 * motion["amplitude"] == pytest.approx(f.stroke)
    else:  # the flap's still-level point, d above the hinge, moves S / 2 each way
        assert f.depth * math.sin(math.radians(motion["amplitude"])) == pytest.approx(f.stroke / 2)
        assert motion["pivot"][:2] == [f.paddle[1], 0.0]
    assert motion["period"] == f.period and motion["ramp"] == f.ramp
    # still water f.depth deep over the lattice
    assert max(b.max[1] for b in scene.blocks) + 0.5 * f.spacing == pytest.approx(f.depth)
