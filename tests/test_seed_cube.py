"""The seed's scene run for 2,000 steps (1 s): finite, inside the box, the block falls, hits the
floor and comes to rest (kinetic energy, sampled every 50 steps, decays after the impact)."""

import numpy as np
import pytest

import sphcore


@pytest.fixture(scope="module", params=["float32", "float64"])
def history(request):
    scene = sphcore.load_scene("seed_cube").replace(precision=request.param)
    sim = sphcore.Solver(scene, backend="cpu")
    m = scene.particle_mass
    lo, hi = np.array(scene.box_min), np.array(scene.box_max)
    samples = []
    for k in range(40):
        sim.step(50)
        x = sim.positions.astype(np.float64)
        v = sim.velocities.astype(np.float64)
        rho = sim.densities.astype(np.float64)
        samples.append(dict(
            step=sim.steps,
            finite=bool(np.isfinite(x).all() and np.isfinite(v).all() and np.isfinite(rho).all()
                        and np.isfinite(sim.pressures).all()),
            inside=bool(((x >= lo) & (x <= hi)).all()),
            ke=0.5 * m * float((v * v).sum()),
            y_min=float(x[:, 1].min()),
            y_max=float(x[:, 1].max()),
        ))
    return dict(scene=scene, sim=sim, samples=samples)


def test_runs_2000_steps(history):
    sim, scene = history["sim"], history["scene"]
    assert sim.steps == 2000
    assert sim.time == pytest.approx(2000 * scene.time_step)
    assert sim.n_particles == 1000


def test_all_finite_and_inside_the_box(history):
    for s in history["samples"]:
        assert s["finite"], f"non-finite state at step {s['step']}"
        assert s["inside"], f"a particle left the box by step {s['step']}"


def test_block_falls_and_hits_the_floor(history):
    samples, scene = history["samples"], history["scene"]
    floor = scene.box_min[1]
    start_bottom = scene.blocks[0].min[1]
    hit = next((i for i, s in enumerate(samples) if s["y_min"] <= floor + 1e-6), None)  # the floor as float32 spells it
    assert hit is not None, "the block never reached the floor"
    # free fall from 0.1 m takes sqrt(2 * 0.1 / 9.81) = 0.143 s = 286 steps; pressure pulls the
    # (under-dense) block together meanwhile, so allow a wide window
    assert 100 <= samples[hit]["step"] <= 600
    # at the end the fluid lies at the bottom, well below where the block started
    assert samples[-1]["y_max"] < floor + 0.5 * (start_bottom - floor)


def test_kinetic_energy_decays_after_impact(history):
    samples = history["samples"]
    ke = np.array([s["ke"] for s in samples])
    peak = int(np.argmax(ke))
    # the peak is early (fall and impact), not at the end
    assert samples[peak]["step"] <= 700
    assert ke[peak] > 0.1  # J: a 1 kg block falling 0.1 m gains ~1 J
    # well below the peak at the end, and over the whole last quarter of the run
    assert ke[-1] < 0.05 * ke[peak], ke
    assert ke[-10:].max() < 0.05 * ke[peak], ke
    # the decay is steady: the mean of each 500-step window after the peak is below the previous one's
    # (up to the small residual sloshing at the end)
    windows = [ke[i:i + 10].mean() for i in range(peak, len(ke) - 9, 10)]
    for a, b in zip(windows, windows[1:]):
        assert b < a or b < 0.02 * ke[peak], windows
