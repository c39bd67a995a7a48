"""The wave maker's physics (issue 42's validation): a piston in a coarse flume makes the waves
linear theory predicts.

The references are independent of the run: Biesel's piston transfer function and the linear
dispersion relation (sphcore.waves, tested in tests/test_waves.py against their limits, Hunt's
approximation and the plane wave maker's projection); the measurement is tested there on synthetic
series of known height and length."""

import pytest

from sphcore import waves as W


def test_a_piston_in_a_coarse_flume_makes_biesels_waves_on_the_cpu():
    """kd = 1.2 (T = 0.90 s, L = 1.05 m), 10 particles over the 0.2 m depth (15,125 particles,
    ~6,400 steps over 7.4 s simulated): H within 10% of Biesel's H = 1.159 S, L within 5% of the
    dispersion relation's, measured over 4 steady periods at each gauge before any reflection."""
    f = W.flume_layout(1.2, "piston", particles_per_depth=10)
    r = W.run_flume(f, backend="cpu")
    assert r["backend"] == "cpu" and r["particles"] == 15125
    assert r["H"] == pytest.approx(r["H_theory"], rel=0.10)
    assert r["L"] == pytest.approx(r["L_theory"], rel=0.05)
    # the waves are the same along the gauges 2 to 3 depths out (no standing wave from a reflection)
    assert r["H_spread"] < 0.1 * r["H"]
