"""The validation measurements (sphcore.validation) on synthetic particle sets with known answers,
and a coarse Martin & Moyce dam break held to a bound."""

import dataclasses
import math
import sys
from xml.etree import ElementTree

import numpy as np
import pytest

import sphcore
from helpers import cuda_pair
from sphcore import validation as V

S = 0.01  # spacing of the synthetic sets


def lattice(nx, ny, nz=2, origin=(0.0, 0.0, 0.0)):
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), axis=-1).reshape(-1, 3)
    return (g + 0.5) * S + np.asarray(origin)


def test_surge_front_of_a_block_is_its_far_face():
    x = lattice(17, 5)
    assert V.surge_front(x, S) == pytest.approx(0.17)


def test_surge_front_ignores_droplets_beyond_a_gap_and_follows_a_thin_tongue():
    column = lattice(10, 10)
    tongue = lattice(15, 1, origin=(0.1, 0.0, 0.0))  # one particle high, reaching x = 0.25
    droplet = np.array([[0.40, 0.02, 0.005], [0.41, 0.02, 0.005]])
    x = np.concatenate([column, tongue, droplet])
    assert V.surge_front(x, S) == pytest.approx(0.25)
    # measured from a back wall elsewhere, along another axis
    assert V.surge_front(x[:, ::-1] + [0, 0, 1.0], S, back=1.0, axis=2) == pytest.approx(0.25)


def test_surge_front_is_measured_from_the_back_wall_even_when_the_water_has_left_it():
    assert V.surge_front(lattice(3, 3, origin=(0.5, 0, 0)), S) == pytest.approx(0.53)
    with pytest.raises(ValueError, match="no particles"):
        V.surge_front(np.zeros((0, 3)), S)


def test_residual_height_is_the_top_of_the_water_at_the_wall_not_a_droplet_above_it():
    column = lattice(4, 13)  # 0.13 m high at the wall
    droplet = np.array([[0.005, 0.30, 0.005]])
    assert V.residual_height(np.concatenate([column, droplet]), S) == pytest.approx(0.13)
    # lower further out does not matter; nothing at the wall gives 0
    slope = np.concatenate([lattice(2, 7), lattice(6, 3, origin=(0.02, 0, 0))])
    assert V.residual_height(slope, S) == pytest.approx(0.07)
    assert V.residual_height(lattice(3, 3, origin=(0.2, 0, 0)), S) == 0.0


def test_hydrostatic_errors_of_exact_and_offset_pressures():
    scene = V.hydrostatic_scene(8)
    x = lattice(6, 20, 6, origin=(0.0, 0.003, 0.0))  # the lowest layer need not touch the floor
    surface = x[:, 1].max() + 0.5 * S
    exact = scene.rest_density * 9.81 * (surface - x[:, 1])
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 1.0, len(x))
    noise -= np.bincount(np.round((x[:, 1] - x[:, 1].min()) / S).astype(int), weights=noise)[
        np.round((x[:, 1] - x[:, 1].min()) / S).astype(int)] / 36  # zero mean in each layer
    e = V.hydrostatic_errors(x, exact + noise, scene, S)
    assert e["depth"] == pytest.approx(0.203)
    assert abs(e["bottom_pressure_error"]) < 1e-12 and e["profile_pressure_error"] < 1e-12
    e = V.hydrostatic_errors(x, 1.02 * exact + 50.0, scene, S)
    scale = scene.rest_density * 9.81 * 0.203
    assert e["bottom_pressure_error"] == pytest.approx((0.02 * exact.max() + 50.0) / scale, rel=1e-9)
    assert e["profile_pressure_error"] == pytest.approx(e["bottom_pressure_error"], rel=1e-9)  # deepest is worst


def test_spheroid_area_against_its_surface_integrated_numerically():
    assert V.spheroid_area(0.3, 0.3) == pytest.approx(4 * math.pi * 0.09, rel=1e-12)
    for a, c in [(0.3, 0.5), (0.5, 0.3), (0.2, 0.2 * 1.001)]:  # prolate, oblate, nearly round
        # the spheroid of revolution (a sin t, c cos t): area = 2 pi int a sin t sqrt(a^2 cos^2 t + c^2 sin^2 t) dt
        t = np.linspace(0.0, math.pi, 200001)
        f = 2 * math.pi * a * np.sin(t) * np.sqrt((a * np.cos(t)) ** 2 + (c * np.sin(t)) ** 2)
        assert V.spheroid_area(a, c) == pytest.approx(float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t))), rel=1e-9)
    with pytest.raises(ValueError, match="positive"):
        V.spheroid_area(0.0, 1.0)


def test_mode2_area_of_a_ball_stretched_into_a_spheroid():
    rng = np.random.default_rng(3)
    ball = rng.uniform(-1.0, 1.0, (60000, 3))
    ball = 0.05 * ball[np.linalg.norm(ball, axis=1) <= 1.0]
    assert V.mode2_area(ball, ball, 0.05) == pytest.approx(4 * math.pi * 0.05**2, rel=1e-12)
    for stretch in (1.2, 0.8):  # along z, the volume kept: a spheroid of semi-axes 0.05 / sqrt(s), 0.05 s
        squeezed = ball * np.array([stretch**-0.5, stretch**-0.5, stretch])
        exact = V.spheroid_area(0.05 * stretch**-0.5, 0.05 * stretch)
        assert V.mode2_area(squeezed, ball, 0.05) == pytest.approx(exact, rel=1e-9)
        # about another axis, and moved: the same
        moved = squeezed[:, [2, 0, 1]] + 0.3
        assert V.mode2_area(moved, ball[:, [2, 0, 1]], 0.05, axis=0) == pytest.approx(exact, rel=1e-9)
    with pytest.raises(ValueError, match="axis"):
        V.mode2_area(ball, ball, 0.05, axis=3)


def test_surface_energy_sigma_of_a_damped_oscillator_with_known_tension():
    # dK/dt = -sigma dA/dt - lam K: kinetic energy traded for area, and lost in proportion to itself
    sigma, lam, dt = 7.0, 3.0, 1e-5
    t = np.arange(0.0, 0.4, dt)
    area = 1e-3 * np.sin(15.0 * t) ** 2 * np.exp(-0.5 * t) + 0.05
    k = np.empty_like(t)
    k[0] = 8e-3
    for n in range(len(t) - 1):  # trapezoidal in K, matching what the fit integrates
        k[n + 1] = (k[n] * (1 - 0.5 * lam * dt) - sigma * (area[n + 1] - area[n])) / (1 + 0.5 * lam * dt)
    every = slice(None, None, 400)  # sampled as a run is, every 4 ms
    s, l = V.surface_energy_sigma(t[every], k[every], area[every])
    assert s == pytest.approx(sigma, rel=2e-3) and l == pytest.approx(lam, rel=2e-2)
    s, _ = V.surface_energy_sigma(t, k + 2e-5 * np.random.default_rng(0).standard_normal(t.size), area)
    assert s == pytest.approx(sigma, rel=1e-2)  # noise in K
    with pytest.raises(ValueError, match="one length"):
        V.surface_energy_sigma(t[:3], k[:3], area[:3])


def test_oscillation_frequency_of_a_damped_cosine_sampled_coarsely():
    t = np.arange(0.0, 3.0, 0.013)  # ~37 samples a period, not aligned with the crossings
    q = np.exp(-0.8 * t) * np.cos(12.0 * t + 0.4)
    assert V.oscillation_frequency(t, q) == pytest.approx(12.0, rel=2e-3)
    # later crossings sunk in noise are left out by counting only the first ones
    noisy = np.where(t < 1.2, q, 0.3 * np.random.default_rng(0).standard_normal(t.size) * np.exp(-0.8 * t))
    assert V.oscillation_frequency(t, noisy, crossings=6) == pytest.approx(12.0, rel=2e-3)
    assert np.isnan(V.oscillation_frequency(t[:20], q[:20]))  # one crossing: no frequency
    with_three = np.flatnonzero(np.sign(q[1:]) != np.sign(q[:-1]))[2] + 2  # samples to the third crossing
    assert np.isfinite(V.oscillation_frequency(t[:with_three], q[:with_three]))
    assert np.isnan(V.oscillation_frequency(t[:with_three], q[:with_three], least=4))
    with pytest.raises(ValueError, match="least"):
        V.oscillation_frequency(t, q, least=2)
    # an offset mean: the half periods alternate (0.19 and 0.33 s here: the median of the first
    # five half periods would give 16.3 rad/s), the full ones do not
    assert V.oscillation_frequency(t, np.cos(12.0 * t + 0.4) + 0.4) == pytest.approx(12.0, rel=2e-3)


def test_martin_moyce_errors_of_the_measurements_themselves_and_of_a_delayed_copy():
    front, height = V.martin_moyce_data()
    a = V.MARTIN_MOYCE_A
    scale = math.sqrt(9.81 / a)
    T = np.union1d(np.linspace(0.0, 3.3, 400), np.r_[front[:, 0], height[height[:, 0] < 3.3, 0]])
    Z = np.interp(T, *front.T)
    H = np.interp(T, *height.T)
    e = V.martin_moyce_errors(T / scale, Z * a, H * a)
    assert e["front_error"] < 1e-9 and e["front_error_shifted"] < 1e-9 and e["height_error"] < 1e-9
    assert e["height_error_shifted"] < 1e-9
    # the same run 0.2 later in T: off by up to the front's rise over 0.2, and the shift finds it;
    # the height, compared at the front's shift, is then exact too (it is delayed alike)
    late = V.martin_moyce_errors((T + 0.2) / scale, Z * a, H * a)
    assert late["front_error"] > 0.2 and late["front_error_shifted"] < 1e-9
    assert late["shift"] == pytest.approx(-0.2, abs=0.01)
    assert late["height_error"] > 0.02 and late["height_error_shifted"] < 0.005
    # a height that is late while the front is not: the front's shift is 0 and cannot hide it
    lagging = V.martin_moyce_errors(T / scale, Z * a, np.interp(T - 0.3, *height.T) * a)
    assert lagging["shift"] == pytest.approx(0.0, abs=0.01)
    assert lagging["height_error_shifted"] == pytest.approx(lagging["height_error"]) and lagging["height_error"] > 0.05


def test_the_column_settled_behind_the_gate_is_at_rest_and_in_it():
    """settle_behind_gate (16 across, analytic walls, CPU): every particle stays within the gate's
    box [0, a], the speed the last damping interval leaves is small against the collapse's sqrt(g a)
    = 0.75 m/s, and the column keeps its height: its top stays within a spacing of the lattice's,
    where the lattice released at once, compressed above rho0 (beside the walls most), bursts up."""
    scene = V.martin_moyce_scene(16, wall_boundary="analytic")
    a, s = V.MARTIN_MOYCE_A, scene.blocks[0].spacing
    lattice_top = sphcore.Solver(scene, backend="cpu").positions[:, 1].max()
    settled = V.settle_behind_gate(scene, backend="cpu")
    x = settled["positions"]
    assert x.shape == (scene.n_particles, 3) and np.isfinite(x).all()
    assert x[:, 0].min() >= 0.0 and x[:, 0].max() <= a * (1 + 1e-6)
    assert settled["settled_speed"] < 0.05, settled["settled_speed"]
    assert abs(x[:, 1].max() - lattice_top) < s, (x[:, 1].max(), lattice_top)
    with pytest.raises(ValueError, match="damp_every"):
        V.settle_behind_gate(scene, backend="cpu", seconds=0.01, damp_every=0.02)


def test_martin_moyce_scene_at_a_resolution():
    s = V.martin_moyce_scene(24)
    spacing = V.MARTIN_MOYCE_A / 24
    assert s.n_particles == 24 * 24 * 4
    assert s.smoothing_radius == pytest.approx(2 * spacing)
    assert s.particle_mass == pytest.approx(s.rest_density * spacing**3)
    x, _ = s.initial_state()
    assert V.surge_front(x, spacing) == pytest.approx(V.MARTIN_MOYCE_A)
    assert V.residual_height(x, spacing) == pytest.approx(V.MARTIN_MOYCE_A)
    with pytest.raises(ValueError, match="particles_per_width"):
        V.martin_moyce_scene(2)


def test_a_coarse_dam_break_follows_martin_and_moyce():
    """24 particles across the column (2,304 in all, CPU, float32, analytic walls, settled behind
    the gate as the experiment starts), averaged over four starts (the lattice and three 5%-jittered
    ones, as the accuracy study averages): one run is chaotic (its front error follows the tongue's
    break-up), so a bound on one run holds by the luck of its rounding. The bounds on the mean of
    four lie a few of its standard errors above the mean over many starts (bench/NOTES.md,
    "Accuracy: what the validation cases found"). (Unsettled, from the lattice with the seed's walls,
    the slab shrinks under those walls as it falls: the residual height errs several times more.)"""
    from sphcore import accuracy

    kwargs = {"particles_per_width": 24, "wall_boundary": "analytic"}
    runs = [accuracy.run_once("martin_moyce", kwargs, "cpu", seed) for seed in range(4)]
    mean = {k: float(np.mean([r[k] for r in runs])) for k in ("front_error_shifted", "shift", "height_error")}
    assert mean["front_error_shifted"] < 0.17, mean
    assert abs(mean["shift"]) < 0.3, mean
    assert mean["height_error"] < 0.1, mean


# --- SPHERIC test 2 ------------------------------------------------------------------------------


def test_gauge_heights_are_the_top_of_the_water_at_each_gauge():
    spacing, mid_z = 0.02, 0.5
    # columns of particles at the first three gauges, 5, 10 and 1 particles high; none at the fourth;
    # a taller column off the mid-plane and one a gauge's spacing away in x do not count
    cols = []
    for gx, n in zip((0.496, 0.992, 1.488), (5, 10, 1)):
        cols += [(gx + 0.5 * spacing, (k + 0.5) * spacing, mid_z - 0.5 * spacing) for k in range(n)]
    cols += [(0.496, (k + 0.5) * spacing, mid_z + 1.5 * spacing) for k in range(30)]
    cols += [(2.638 + spacing, (k + 0.5) * spacing, mid_z) for k in range(30)]
    h = V.gauge_heights(np.array(cols), spacing, mid_z)
    assert h == pytest.approx({"H_x0.496_m": 0.1, "H_x0.992_m": 0.2, "H_x1.488_m": 0.02, "H_x2.638_m": 0.0})


def test_spheric2_errors_of_the_measured_series_itself_are_zero():
    t_data, h_data = V.spheric2_data()
    assert set(h_data) == set(V.SPHERIC2_GAUGES) and t_data[0] < 1e-3 and t_data[-1] > 7
    t = np.arange(0.0, 6.0 + 1e-9, 0.01)
    exact = V.spheric2_errors(t, {g: np.interp(t, t_data, h) for g, h in h_data.items()})
    late = V.spheric2_errors(t, {g: np.interp(t - 0.1, t_data, h) for g, h in h_data.items()})
    for g, e in exact.items():
        assert e["rms_error"] == pytest.approx(0, abs=1e-12) and e["mean_error"] == pytest.approx(0, abs=1e-12)
        assert 0.0 <= e["wets_at_measured"] < 6.0 and abs(e["wets_at"] - e["wets_at_measured"]) <= 0.01
        assert late[g]["rms_error"] > 0.01
    # H4 (x = 2.638 m) stands in the column at the start; the front then reaches H3, H2 and H1 in
    # turn (in the experiment's series: 0.22, 0.37 and 0.92 s), and a series 0.1 s late arrives 0.1 s
    # late
    arrivals = [exact[g]["wets_at_measured"] for g in ("H_x2.638_m", "H_x1.488_m", "H_x0.992_m", "H_x0.496_m")]
    assert arrivals == sorted(arrivals) and arrivals[0] < 0.01 < 0.2 < arrivals[1]
    for g in ("H_x1.488_m", "H_x0.992_m", "H_x0.496_m"):
        assert late[g]["wets_at"] == pytest.approx(exact[g]["wets_at"] + 0.1, abs=0.011)
    assert V.first_wet([0.0, 1.0], [0.0, 0.0]) != V.first_wet([0.0, 1.0], [0.0, 0.0])  # nan: never wet
    with pytest.raises(ValueError, match="until and sample"):
        V.run_spheric2(sphcore.load_scene("obstacle_dam_break"), backend="cpu", until=-1.0)


# --- the study (sphcore.accuracy) ----------------------------------------------------------------


def test_pareto_front_keeps_the_runs_nothing_beats_in_both_time_and_error():
    from sphcore.accuracy import pareto
    rows = [{"wall_s": t, "error": e} for t, e in [(1.0, 0.5), (2.0, 0.2), (3.0, 0.3), (4.0, 0.1), (0.5, 0.9), (2.0, 0.25)]]
    assert pareto(rows) == {0, 1, 3, 4}


def _fields_match(a, b, rel: float) -> list[str]:
    """The names of the (nested) scene fields where a and b differ, numbers beyond a relative rel
    (a scene file's numbers are rounded; description and name are not settings)."""
    if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b) and type(a) is type(b):
        return [f"{f.name}.{d}" if d else f.name for f in dataclasses.fields(a)
                if f.name not in ("name", "description")
                for d in _fields_match(getattr(a, f.name), getattr(b, f.name), rel)]
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return [""] if len(a) != len(b) else [d for x, y in zip(a, b) for d in _fields_match(x, y, rel)]
    if isinstance(a, float) or isinstance(b, float):
        return [] if math.isclose(a, b, rel_tol=rel) else [""]
    return [] if a == b else [""]


def test_the_built_in_validation_scenes_are_settings_of_the_quick_sweep():
    """Their defaults are to be settings on the sweep's Pareto front (issue 7; README says which
    sweep), so each must be one of its settings: martin_moyce 16 across with analytic walls, the
    hydrostatic tank 10 deep with DFSPH at tolerance 0.01 and analytic walls."""
    from sphcore import accuracy

    settings = {(case, label): kwargs for case, _, label, kwargs in accuracy.sweep(quick=True)}
    column = settings[("martin_moyce", "16 across")]
    tank = settings[("hydrostatic", "10 deep, DFSPH, tolerance 0.01, analytic walls")]
    assert _fields_match(sphcore.load_scene("martin_moyce"), V.martin_moyce_scene(**column), 1e-4) == []
    assert _fields_match(sphcore.load_scene("hydrostatic_tank"), V.hydrostatic_scene(**tank), 1e-12) == []
    # and the comparison can fail: the sweep's WCSPH tank of the same size is another setting
    assert "pressure_solver" in _fields_match(sphcore.load_scene("hydrostatic_tank"), V.hydrostatic_scene(10), 1e-12)


@pytest.mark.parametrize("quick", [True, False])
def test_every_row_of_the_sweep_runs_the_walls_its_label_names(quick):
    """A row's label names its walls ("seed walls", "analytic walls", "wall particles"); the others
    run the case's own: analytic for the column (settled behind the gate), the seed's for the tank's
    rows without a pressure solver. (The column's scene defaults to analytic walls: a row of seed
    walls must set them, not inherit the default.)"""
    from sphcore import accuracy

    named = {"seed walls": "seed", "analytic walls": "analytic", "wall particles": "particles"}
    default = {"martin_moyce": "analytic", "hydrostatic": "seed"}
    for case, _, label, kwargs in accuracy.sweep(quick=quick):
        scene = (V.martin_moyce_scene if case == "martin_moyce" else V.hydrostatic_scene)(**kwargs)
        said = [walls for words, walls in named.items() if words in label]
        assert len(said) <= 1, label
        assert scene.wall_boundary == (said[0] if said else default[case]), (case, label)


def test_the_study_writes_its_csv_tables_and_plots(tmp_path, monkeypatch, capsys):
    from sphcore import accuracy
    monkeypatch.setattr(accuracy, "sweep", lambda quick: [
        ("martin_moyce", "resolution", "8 across", {"particles_per_width": 8}),
        ("martin_moyce", "resolution", "12 across", {"particles_per_width": 12}),
        ("hydrostatic", "resolution", "8 deep", {"particles_per_depth": 8})])
    assert accuracy.main(["--quick", "--backend", "cpu", "--out", str(tmp_path), "--target", "10", "--repeats", "2"]) == 0
    rows = (tmp_path / "accuracy.csv").read_text().splitlines()
    assert rows[0].startswith("case,knob,setting,error,error_spread,repeats,wall_s,steps,particles,backend") and len(rows) == 4
    table = (tmp_path / "accuracy.md").read_text()
    assert "| resolution | 12 across | 576 |" in table and "### hydrostatic" in table and "depth_error" in table
    drawn = {}
    for case in ("martin_moyce", "hydrostatic"):
        drawn[case] = (tmp_path / f"{case}.svg").read_bytes()
        root = ElementTree.fromstring(drawn[case])
        assert root.tag == "{http://www.w3.org/2000/svg}svg"
        assert f"{case}: error against wall time (cpu)" in drawn[case].decode()
        (tmp_path / f"{case}.svg").unlink()
    assert "cheapest setting with front_error_shifted <= 10: resolution: 8 across" in capsys.readouterr().out
    # the plots again from the CSV alone: the same files, byte for byte
    assert accuracy.main(["--plot", str(tmp_path), "--target", "10"]) == 0
    for case in ("martin_moyce", "hydrostatic"):
        assert (tmp_path / f"{case}.svg").read_bytes() == drawn[case]


def _plot_rows(settings):
    return [{"case": "hydrostatic", "knob": "k", "setting": name, "error": error, "error_spread": sd, "wall_s": wall}
            for name, wall, error, sd in settings]


def test_the_plot_draws_every_setting_the_pareto_front_and_the_cheapest_within_the_target():
    from sphcore import accuracy
    rows = _plot_rows([("slow, exact", 4.0, 0.002, 0.001), ("quick, rough", 0.1, 0.5, 0.1),
                       ("dominated", 2.0, 0.3, 0.05), ("middle", 0.5, 0.008, 0.004), ("tie in time", 0.5, 0.02, 0.0),
                       ("blows up", math.nan, math.inf, 0.0), ("mid-rough", 0.2, 0.1, 0.2)])
    # the front by brute force: no other finite row as quick and as accurate, and better in one
    finite = [i for i, r in enumerate(rows) if math.isfinite(r["error"])]
    front = {i for i in finite if not any(
        rows[j]["wall_s"] <= rows[i]["wall_s"] and rows[j]["error"] <= rows[i]["error"]
        and (rows[j]["wall_s"] < rows[i]["wall_s"] or rows[j]["error"] < rows[i]["error"]) for j in finite)}
    assert accuracy.pareto(rows) == front == {0, 1, 3, 6}
    fig = accuracy.plot_figure("hydrostatic", rows, front, 0.01, "cpu")
    ax = fig.axes[0]
    assert ax.get_xscale() == ax.get_yscale() == "log"
    points = ax.containers[0].lines[0]  # the errorbar's markers: every finite setting
    assert list(zip(points.get_xdata(), points.get_ydata())) == [(rows[i]["wall_s"], rows[i]["error"]) for i in finite]
    lines = {line.get_label(): line for line in ax.lines}
    chain = sorted(front, key=lambda i: rows[i]["wall_s"])
    assert list(lines["Pareto front"].get_xdata()) == [rows[i]["wall_s"] for i in chain]
    assert list(lines["Pareto front"].get_ydata()) == [rows[i]["error"] for i in chain]
    assert [t.get_text() for t in ax.texts] == [rows[i]["setting"] for i in chain]
    assert list(lines["target 0.01"].get_ydata()) == [0.01, 0.01]
    star = lines["cheapest within the target: middle"]  # 0.008 in 0.5 s; "slow, exact" is dearer
    assert (list(star.get_xdata()), list(star.get_ydata())) == ([0.5], [0.008])
    # the spread's bars: +sd above, and below at most 90% of the error (a log axis has no zero)
    bars = ax.containers[0].lines[2][0].get_segments()
    assert [tuple(b[:, 1]) for b in bars] == [(r["error"] - min(r["error_spread"], 0.9 * r["error"]),
                                               r["error"] + r["error_spread"]) for r in (rows[i] for i in finite)]
    # the axes hold every point, its bars and the target, with room around them
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert x0 < 0.1 and x1 > 4.0 and y0 < 0.002 - 0.001 and y1 > 0.5 + 0.1
    # no setting within the target: no star
    none = accuracy.plot_figure("hydrostatic", rows, front, 0.001)
    assert not any(line.get_label().startswith("cheapest") for line in none.axes[0].lines)
    # one setting: axes of a width, not a point (matplotlib's autoscale of one point on log axes)
    one = accuracy.plot_figure("hydrostatic", _plot_rows([("only", 0.243, 0.678, 0.1)]), {0}, 10.0).axes[0]
    (x0, x1), (y0, y1) = one.get_xlim(), one.get_ylim()
    assert x0 == pytest.approx(0.243 / 1.5) and x1 == pytest.approx(0.243 * 1.5)
    assert y0 == pytest.approx(0.578 / 1.5) and y1 == pytest.approx(10.0 * 1.5)


def test_the_study_keeps_its_csv_and_tables_without_matplotlib(tmp_path, monkeypatch, capsys):
    from sphcore import accuracy
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError
    monkeypatch.setattr(accuracy, "sweep", lambda quick: [("hydrostatic", "resolution", "8 deep", {})])
    monkeypatch.setattr(accuracy, "run", lambda case, kwargs, backend, repeats: {
        "error": 0.02, "error_spread": 0.01, "repeats": repeats, "wall_s": 0.3, "steps": 10, "particles": 64,
        "depth_error": 0.01, "profile_pressure_error": 0.1})
    assert accuracy.main(["--backend", "cpu", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "matplotlib is not installed" in out and f"python -m sphcore.accuracy --plot {tmp_path}" in out
    assert "no setting meets bottom_pressure_error <= 0.01" in out  # the tank's own target
    assert (tmp_path / "accuracy.csv").is_file() and "| resolution | 8 deep |" in (tmp_path / "accuracy.md").read_text()
    assert not list(tmp_path.glob("*.svg"))
    assert accuracy.main(["--plot", str(tmp_path)]) == 1


def test_the_plots_csv_reader_names_a_bad_line_and_column(tmp_path):
    from sphcore import accuracy
    good = "case,knob,setting,error,error_spread,wall_s,backend,non_finite\n" \
           "hydrostatic,k,a,0.1,0.01,0.5,cpu,\nhydrostatic,k,b,inf,0,nan,cpu,1 of 3 starts: step 7\n"
    (tmp_path / "accuracy.csv").write_text(good)
    rows = accuracy.read_rows(tmp_path / "accuracy.csv")["hydrostatic"]
    assert rows[0] == {"case": "hydrostatic", "knob": "k", "setting": "a", "error": 0.1, "error_spread": 0.01,
                       "wall_s": 0.5, "backend": "cpu"}
    assert rows[1]["error"] == math.inf and rows[1]["non_finite"] == "1 of 3 starts: step 7"
    (tmp_path / "accuracy.csv").write_text(good.replace("0.5,cpu", "half,cpu"))
    with pytest.raises(ValueError, match=r"line 2: column 'wall_s' must be a number, got 'half'"):
        accuracy.read_rows(tmp_path / "accuracy.csv")
    (tmp_path / "accuracy.csv").write_text("case,setting\nhydrostatic,a\n")
    with pytest.raises(ValueError, match="line 2: missing error, error_spread, wall_s"):
        accuracy.read_rows(tmp_path / "accuracy.csv")
    (tmp_path / "accuracy.csv").write_text(good.replace("hydrostatic,k,b", "tank,k,b"))
    with pytest.raises(ValueError, match="line 3: case 'tank' is none of martin_moyce, hydrostatic"):
        accuracy.read_rows(tmp_path / "accuracy.csv")
    with pytest.raises(SystemExit):
        accuracy.main(["--plot", str(tmp_path / "nowhere")])


def test_wall_boundary_particles_put_the_walls_boundary_particles_in_the_density():
    plain = V.hydrostatic_scene(10)
    walled = plain.replace(wall_boundary="particles")
    a, b = sphcore.Solver(plain, backend="cpu"), sphcore.Solver(walled, backend="cpu")
    assert a.memory()["obstacles"] == 0 < b.memory()["obstacles"]
    assert walled.effects == plain.effects  # walls, not the obstacles effect
    floor = a.positions[:, 1] < 0.01
    assert (b.densities[floor] > a.densities[floor] + 0.2 * plain.rest_density).all()
    with pytest.raises(sphcore.SceneError, match="'wall_boundary' = 'particles' needs walls = true"):
        plain.replace(wall_boundary="particles", walls=False)
    with pytest.raises(sphcore.SceneError, match="'wall_boundary' must be one of seed, analytic, particles"):
        plain.replace(wall_boundary="glass")


def test_analytic_walls_fill_the_half_space_beyond_a_face():
    """The core's phi(d) (stages.hpp), seen through a particle's density at distance d from the
    floor, against the poly6 sum of a fine lattice filling the half-space below it (float64)."""
    h = 0.02
    base = V.hydrostatic_scene(10).replace(precision="float64", smoothing_radius=h, particle_mass=1e-3,
                                           box_min=[-0.5, 0.0, -0.5], box_max=[0.5, 0.3, 0.5],
                                           block=[dict(min=[0.0, 0.1, 0.0], count=[1, 1, 1], spacing=0.01)])
    walled = base.replace(wall_boundary="analytic")
    fine = h / 40
    g = np.arange(-h, h + fine / 2, fine)
    X, Y, Z = np.meshgrid(g, g[g < 0] + fine / 2, g, indexing="ij")
    for d in (0.0, 0.25 * h, 0.5 * h, 0.9 * h, 1.1 * h):
        x = np.array([[0.0, d, 0.0]])
        rho = [sphcore.Solver(s, backend="cpu", positions=x).densities[0] for s in (base, walled)]
        r2 = X**2 + (Y - d) ** 2 + Z**2
        half_space = (315 / (64 * np.pi * h**9) * np.clip(h * h - r2, 0, None) ** 3).sum() * fine**3
        # (the quadrature's own error: 1e-3 of the wall's largest share, rho0 / 2)
        assert rho[1] - rho[0] == pytest.approx(walled.rest_density * half_space, rel=2e-3, abs=0.5), d
    assert rho[1] == rho[0]  # beyond h: nothing


@pytest.mark.parametrize("form", ["seed", "monaghan"])
@pytest.mark.parametrize("face", ["floor", "side"])
def test_analytic_walls_push_as_the_hydrostatic_fluid_they_stand_for(face, form):
    """A lone particle at distance d from the floor or a side wall: its acceleration in one step from
    rest (stages.hpp: the wall's p_i part and its pressure gradient's) against the pressure force of
    a fine lattice of rest-density fluid filling the half-space beyond the face, at the pressure of
    fluid at rest in that form, p_b = p_i + grad p . (x_b - x_i), summed pair by pair (float64)."""
    h, m, dt = 0.02, 6e-3, 1e-6  # m: the particle's own share keeps p_i > 0 (the walls push only then)
    scene = V.hydrostatic_scene(10, pressure_force=form).replace(
        precision="float64", wall_boundary="analytic", time_stepping="fixed", time_step=dt, smoothing_radius=h,
        particle_mass=m, box_min=[-0.5, 0.0, -0.5], box_max=[0.5, 0.3, 0.5],
        block=[dict(min=[0.0, 0.1, 0.0], count=[1, 1, 1], spacing=0.01)])
    rho0, g = scene.rest_density, np.array(scene.gravity)
    axis, wall = (1, 0.0) if face == "floor" else (0, -0.5)  # the floor y = 0, or the side x = -0.5
    fine, normal = h / 60, h / 240  # the midpoint rule's error goes as their squares
    across = np.arange(-h, h + fine / 2, fine)
    beyond = -(np.arange(240) + 0.5) * normal
    for d in (0.25 * h, 0.5 * h, 0.75 * h):
        x = np.array([0.0, 0.15, 0.0])
        x[axis] = wall + d
        sim = sphcore.Solver(scene, backend="cpu", positions=x[None, :])
        rho_i, p_i = sim.densities[0], sim.pressures[0]
        assert p_i > 0
        sim.step(1)
        a = sim.velocities[0] / dt
        grids = [across] * 3
        grids[axis] = beyond  # the fluid's offsets from the face's point nearest the particle
        r = -np.stack(np.meshgrid(*grids, indexing="ij"), -1).reshape(-1, 3)
        r[:, axis] += d  # x_i - x_b
        rl = np.sqrt(np.einsum("ij,ij->i", r, r))
        inside = rl < h
        r, rl = r[inside], rl[inside]
        grad = (-45 / (np.pi * h**6) * (h - rl) ** 2 / rl)[:, None] * r
        c = 0.5 if form == "seed" else rho_i / rho0  # the form's share of a linear field's gradient
        p_b = p_i + rho_i / c * (-r) @ g  # at rest: c grad p = rho_i g
        factor = 0.5 * (p_i + p_b) / rho0 if form == "seed" else rho_i * (p_i / rho_i**2 + p_b / rho0**2)
        force = -(rho0 * fine * fine * normal * factor[:, None] * grad).sum(axis=0)
        want = force / rho_i + g
        # (the quadrature's own error: 1.2e-4 of the push at 0.75 h, less nearer)
        np.testing.assert_allclose(a, want, rtol=0, atol=5e-4 * np.abs(want - g).max(), err_msg=f"{face} {d / h}")


def test_the_tank_is_measured_over_the_whole_steps_that_cover_the_window():
    scene = V.hydrostatic_scene(4, time_stepping="fixed", time_step=0.001)
    r = V.run_hydrostatic(scene, backend="cpu", settle=0.05, window=0.0105)
    sim = sphcore.Solver(scene, backend="cpu")
    sim.advance(0.05)
    settled = sim.steps
    x, p = np.zeros((sim.n_particles, 3)), np.zeros(sim.n_particles)
    for _ in range(11):  # 10.5 ms of 1 ms steps: 11 whole steps, equal weights
        sim.step(1)
        x, p = x + sim.positions, p + sim.pressures
    want = V.hydrostatic_errors(x / 11, p / 11, scene, float(scene.blocks[0].spacing))
    assert r["steps"] == settled + 11
    assert r["bottom_pressure_error"] == pytest.approx(want["bottom_pressure_error"], rel=1e-9, abs=1e-12)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="window must be a finite number of seconds >= 0"):
            V.run_hydrostatic(scene, backend="cpu", window=bad)


def test_analytic_walls_keep_the_tank_at_the_depth_its_mass_fills():
    seed = V.run_hydrostatic(V.hydrostatic_scene(10), backend="cpu", settle=0.5)
    analytic = V.run_hydrostatic(V.hydrostatic_scene(10, wall_boundary="analytic"), backend="cpu", settle=0.5)
    # the seed's walls: the fluid beside them counts no neighbours beyond them, looks thin, and packs
    assert seed["depth_error"] < -0.3
    # the analytic walls supply the share the fluid beside them misses: the depth within a fraction
    # of a layer (a layer is a tenth of this tank's depth)
    assert abs(analytic["depth_error"]) < 0.08


def test_monaghan_pressure_force_carries_the_tank_with_the_full_gradient():
    """Settled, a tank's equation-of-state pressure grows with depth as rho g with Monaghan's pressure
    force, and as 2 rho g with the seed's, which is half the gradient (bench/NOTES.md): the slope of
    p(y) over the particles more than h from the floor and from the surface, after 1 s."""
    slopes = {}
    for form in ("seed", "monaghan"):
        scene = V.hydrostatic_scene(20, pressure_force=form)
        sim = sphcore.Solver(scene, backend="cpu")
        sim.advance(1.0)
        y, p = sim.positions[:, 1].astype(np.float64), sim.pressures.astype(np.float64)
        core = (y > scene.smoothing_radius) & (y < y.max() - scene.smoothing_radius)
        slopes[form] = -np.polyfit(y[core], p[core], 1)[0] / (scene.rest_density * abs(scene.gravity[1]))
    # the seed's force half the gradient (slope 2), Monaghan's all of it (1): each within what the
    # settling tank's sloshing moves one snapshot's slope by
    assert 1.8 < slopes["seed"] < 2.5
    assert 0.85 < slopes["monaghan"] < 1.2


@pytest.mark.cuda
@pytest.mark.parametrize("form", ["seed", "monaghan"])
@pytest.mark.parametrize("walls", ["analytic", "particles"])
def test_cuda_walls_match_the_cpu(walls, form):
    scene = V.hydrostatic_scene(10, wall_boundary=walls, pressure_force=form)
    cpu, gpu = cuda_pair(scene)
    for s in (cpu, gpu):
        s.step(200)
    np.testing.assert_allclose(gpu.densities, cpu.densities, rtol=1e-5)
    np.testing.assert_allclose(gpu.positions, cpu.positions, rtol=0, atol=1e-5)


def test_virial_pressure_of_a_resting_lattice_is_its_pair_forces_moment():
    """A lattice at rest in zero gravity (no surface tension): the virial pressure inside a sphere
    is (N / (6 V)) sum_j x_ij . F_ij of one interior particle (N lattice points in the sphere's
    volume V), F_ij = -m^2 p / rho^2 grad W_spiky (the seed's force with p_i = p_j), summed here
    over the lattice by brute force."""
    from sphcore.scene import scene_from_toml
    spacing, h = 0.01, 0.02
    scene = scene_from_toml(f"""
precision = "float64"
effects = []
viscosity = 0.0
gravity = [0.0, 0.0, 0.0]
smoothing_radius = {h}
particle_mass = 0.00105
box_min = [0.0, 0.0, 0.0]
box_max = [0.3, 0.3, 0.3]
[[block]]
min = [0.05, 0.05, 0.05]
count = [20, 20, 20]
spacing = {spacing}
""")
    sim = sphcore.Solver(scene, backend="cpu")  # the state's densities and pressures, before any step
    centre = np.full(3, 0.05 + 9.5 * spacing)
    got = V.virial_pressure(sim, centre, 4 * spacing)
    x = sim.positions
    mid = np.argmin(np.linalg.norm(x - centre, axis=1))
    rho, p = sim.densities[mid], sim.pressures[mid]
    assert p > 100  # a real pressure to weigh (the mass is 5% over rest)
    d = x[mid] - x
    r = np.linalg.norm(d, axis=1)
    near = (r > 0) & (r < h)
    moment = (45 / (np.pi * h**6) * (h - r[near]) ** 2 * r[near]).sum()  # sum_j -grad_over_r r^2
    inside = (np.linalg.norm(x - centre, axis=1) < 4 * spacing).sum()
    volume = 4 / 3 * np.pi * (4 * spacing) ** 3
    want = inside / volume * scene.particle_mass**2 * p / rho**2 * moment / 6
    assert got == pytest.approx(want, rel=1e-6)
    # per unit volume of fluid, half the EOS pressure (bench/NOTES.md: the seed's force is grad p / 2)
    assert got * volume / (inside * spacing**3) == pytest.approx(0.5 * 0.956 * p, rel=0.03)


def test_virial_pressure_counts_surface_tension_as_the_core_applies_it():
    """Two particles 0.6 h apart with surface tension, at rest: x_12 . F_12 / (3 V) with F_12 written
    out from Akinci et al. 2013 (cohesion and the normals' difference) and the seed's pressure."""
    h, m, gamma = 0.02, 0.001, 0.7
    scene = V.hydrostatic_scene(10).replace(
        effects=["surface_tension"], viscosity=0.0, gravity=[0.0, 0.0, 0.0], surface_tension=gamma,
        precision="float64", smoothing_radius=h, particle_mass=m, artificial_viscosity=0.0,
        block=[dict(min=[0.05, 0.1, 0.05], count=[2, 1, 1], spacing=0.6 * h)])
    sim = sphcore.Solver(scene, backend="cpu")
    rho, p = sim.densities, sim.pressures
    r = 0.6 * h
    grad = -45 / (np.pi * h**6) * (h - r) ** 2  # |grad W| along x_12 / r, times r
    n1 = h * m / rho[1] * grad  # the normals along x_12 (x: 1 minus 2 is -x here; the sign cancels)
    n2 = -h * m / rho[0] * grad
    c = 32 / (np.pi * h**9) * (h - r) ** 3 * r**3  # r > h / 2
    k = -gamma * m * 2 * scene.rest_density / (rho[0] + rho[1])
    x12_dot_f = -m * m * (p[0] + p[1]) / (2 * rho[0] * rho[1]) * grad * r + k * (m * c * r + r * (n1 - n2))
    centre = sim.positions.mean(axis=0)
    volume = 4 / 3 * np.pi * h**3
    assert V.virial_pressure(sim, centre, h) == pytest.approx(x12_dot_f / (3 * volume), rel=1e-9)


def test_a_setting_that_goes_non_finite_is_a_result_of_the_sweep(monkeypatch):
    # a run that goes non-finite from one start of two: the sweep records the setting as such,
    # keeps it off the Pareto front and the plot, and lists it in the table
    from sphcore import accuracy
    from sphcore.errors import SimulationError

    real = accuracy.run_once

    def second_start_blows_up(case, kwargs, backend, seed):
        if seed == 1:
            raise SimulationError("martin_moyce on cpu: the simulation went non-finite at step 7")
        return real(case, kwargs, backend, seed)

    monkeypatch.setattr(accuracy, "run_once", second_start_blows_up)
    bad = accuracy.run("martin_moyce", {"particles_per_width": 6}, "cpu", 2)
    assert bad["error"] == math.inf and bad["non_finite"].startswith("1 of 2 starts: ") and "step 7" in bad["non_finite"]
    assert bad["particles"] == V.martin_moyce_scene(6).n_particles
    good = {"error": 0.1, "error_spread": 0.0, "wall_s": 0.5, "steps": 10, "particles": 36, "front_error": 0.2,
            "height_error": 0.3, "height_error_shifted": 0.25}
    rows = [dict(good, knob="k", setting="fine"), dict(bad, knob="k", setting="blows up")]
    assert accuracy.pareto(rows) == {0}
    table = accuracy.markdown("martin_moyce", rows, {0}, "front_error_shifted", "cpu")
    assert "| blows up |" in table and "non-finite (1 of 2 starts" in table
    ax = accuracy.plot_figure("martin_moyce", rows, {0}, 0.05).axes[0]
    assert len(ax.containers[0].lines[0].get_xdata()) == 1 and "blows up" not in [t.get_text() for t in ax.texts]
