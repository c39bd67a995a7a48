"""The CUDA tests' own checks, run everywhere (no GPU needed):
- the gate (conftest.py): where CUDA cannot run, the CUDA tests are skipped with the cause, or with
  SPHCORE_REQUIRE_CUDA=1 failed with it; pytest in a subprocess on a tiny cuda-marked test, under
  this conftest's hooks, with this machine's CUDA and with each cause stood in;
- the parity helpers' check of what a CUDA solver ran (helpers.assert_ran_on_cuda)."""

import json
import os
import subprocess
import sys
import types
from pathlib import Path
from xml.etree import ElementTree

import pytest

import sphcore
from helpers import (LAYOUTS, REQUIRE_CUDA, SORTS, assert_ran_on_cuda, cuda_skip_reason, cuda_step_layout,
                     cuda_unusable_reason, set_layout)

TESTS = Path(__file__).resolve().parent

# what sphcore.backends()["cuda"]["why"] and build_info()["cuda_compiled"] say for each cause
# (solver.hpp: cuda_usable, cuda_build_description)
CAUSES = {
    "no device": (True, "no GPU: no CUDA device is present"),
    "no driver": (True, "no GPU: the CUDA driver is missing or unusable (CUDA driver version is insufficient "
                        "for CUDA runtime version)"),
    "no kernels": (True, "the GPU (Example GPU, sm_90) has no kernels in this build (compiled for "
                         "sm_80): no kernel image is available for execution on the device"),
    "no CUDA": (False, "not compiled (disabled by SPHCORE_CUDA=OFF)"),
}
REASONS = {
    "no device": "no CUDA device: no CUDA device is present",
    "no driver": "no usable CUDA driver: the CUDA driver is missing or unusable (CUDA driver version is "
                 "insufficient for CUDA runtime version)",
    "no kernels": "a build without kernels for this GPU: " + CAUSES["no kernels"][1],
    "no CUDA": "a build without CUDA: not compiled (disabled by SPHCORE_CUDA=OFF)",
}


@pytest.mark.parametrize("cause", CAUSES)
def test_the_skip_reason_names_the_cause(cause):
    compiled, why = CAUSES[cause]
    assert cuda_unusable_reason(False, why, compiled) == REASONS[cause]
    assert cuda_unusable_reason(True, "usable: Example GPU", True) is None


# The tiny run's conftest: this suite's hooks (tests/conftest.py, loaded under another name), with
# sphcore's account of CUDA replaced by SPHCORE_TEST_CUDA's [usable, why, compiled] where given.
CONFTEST = """
import importlib.util, json, os, sys

sys.path.insert(0, {tests!r})
import sphcore

if os.environ.get("SPHCORE_TEST_CUDA"):
    usable, why, compiled = json.loads(os.environ["SPHCORE_TEST_CUDA"])
    info = sphcore.build_info()
    sphcore.backends = lambda: {{"cpu": {{"usable": True, "why": "always built"}}, "cuda": {{"usable": usable, "why": why}}}}
    sphcore.build_info = lambda: {{**info, "cuda_compiled": compiled}}
spec = importlib.util.spec_from_file_location("sphcore_tests_conftest", {conftest!r})
suite = importlib.util.module_from_spec(spec)
spec.loader.exec_module(suite)
pytest_configure, pytest_runtest_setup, pytest_report_header = (
    suite.pytest_configure, suite.pytest_runtest_setup, suite.pytest_report_header)
"""

TINY = """
import pytest

import sphcore


@pytest.mark.cuda
def test_on_cuda():
    sim = sphcore.Solver("seed_cube", backend="cuda")
    sim.step(2)
    assert sim.backend == "cuda" and sim.steps == 2


def test_elsewhere():
    pass
"""


def tiny_run(tmp_path, required, cuda=None):
    """pytest on TINY under this suite's hooks: its exit status, {test: (outcome, message)} and output."""
    (tmp_path / "pytest.ini").write_text("[pytest]\nmarkers = cuda: needs a CUDA device\n")
    (tmp_path / "conftest.py").write_text(CONFTEST.format(tests=str(TESTS), conftest=str(TESTS / "conftest.py")))
    (tmp_path / "test_tiny.py").write_text(TINY)
    env = {k: v for k, v in os.environ.items() if k not in (REQUIRE_CUDA, "SPHCORE_TEST_CUDA")}
    env["PYTHONPATH"] = os.pathsep.join([str(Path(sphcore.__file__).resolve().parents[1]), env.get("PYTHONPATH", "")])
    if required is not None:
        env[REQUIRE_CUDA] = required
    if cuda is not None:
        env["SPHCORE_TEST_CUDA"] = json.dumps(cuda)
    report = tmp_path / "report.xml"
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rsE", "-p", "no:cacheprovider", f"--junitxml={report}",
                        "test_tiny.py"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    outcomes = {}
    if report.exists():
        for case in ElementTree.parse(report).iter("testcase"):
            child = next(iter(case), None)
            outcomes[case.get("name")] = ("passed", "") if child is None else (child.tag, child.get("message", ""))
    return r.returncode, outcomes, r.stdout + r.stderr


def check_gate(tmp_path, reason, cuda=None, settings=(None, "1")):
    """The tiny cuda-marked test skipped with `reason` (None: passed) with SPHCORE_REQUIRE_CUDA unset
    (None) or 0, failed with it with SPHCORE_REQUIRE_CUDA=1; the unmarked one passed."""
    for required in settings:
        (tmp_path / f"required_{required}").mkdir()
        code, outcomes, out = tiny_run(tmp_path / f"required_{required}", required, cuda)
        assert outcomes["test_elsewhere"] == ("passed", ""), out
        if reason is None:
            assert code == 0 and outcomes["test_on_cuda"] == ("passed", ""), out
        elif required == "1":
            assert code == 1, out
            kind, message = outcomes["test_on_cuda"]
            assert kind == "error", out  # failed in its setup, before its fixtures
            assert f"{REQUIRE_CUDA}=1, but CUDA cannot run here: {reason}" in message, out
            assert f"{REQUIRE_CUDA}=1, but CUDA cannot run here: {reason}" in out
        else:
            assert code == 0 and outcomes["test_on_cuda"] == ("skipped", reason), out
            assert reason in out


def test_this_machines_cuda_tests_skip_or_fail_as_required(tmp_path):
    """Here: where CUDA cannot run, skipped with the cause or failed with it when required; where it
    can, passed either way."""
    check_gate(tmp_path, cuda_skip_reason(), settings=(None, "0", "1"))


@pytest.mark.parametrize("cause", CAUSES)
def test_each_cause_skips_with_its_reason_or_fails_when_required(tmp_path, cause):
    compiled, why = CAUSES[cause]
    check_gate(tmp_path, REASONS[cause], cuda=[False, why, compiled])


def test_a_bad_require_value_is_refused(tmp_path):
    code, _, out = tiny_run(tmp_path, "yes")
    assert code == 4  # pytest's usage error
    assert f"{REQUIRE_CUDA} must be 1 (the CUDA tests must run) or 0 (they may skip), got 'yes'" in out


def test_what_ran_is_checked_against_what_the_test_means(monkeypatch):
    monkeypatch.delenv("SPHCORE_THREADS_PER_PARTICLE", raising=False)
    monkeypatch.delenv("SPHCORE_SORT", raising=False)
    with pytest.raises(AssertionError, match="runs on the cpu backend, not CUDA"):
        assert_ran_on_cuda(sphcore.Solver("seed_cube", backend="cpu"))
    assert len({cuda_step_layout(t, s) for t in LAYOUTS for s in SORTS}) == len(LAYOUTS) * len(SORTS)
    warp = types.SimpleNamespace(backend="cuda", step_layout=cuda_step_layout("32", "lists"))
    for threads, sort in ((None, None), ("32", None), (None, "lists"), ("32", "lists")):
        assert_ran_on_cuda(warp, threads, sort)
    for threads, sort in (("1", None), ("sum_lanes", None), (None, "scan"), ("32", "scan")):
        with pytest.raises(AssertionError, match="the CUDA step layout is .*; the test means"):
            assert_ran_on_cuda(warp, threads, sort)
    # not the step as one graph of kernels
    with pytest.raises(AssertionError, match="the CUDA step layout is"):
        assert_ran_on_cuda(types.SimpleNamespace(backend="cuda", step_layout="cuda"))
    # a layout or sort the environment forces is the one meant
    set_layout(monkeypatch, "sum_lanes")
    with pytest.raises(AssertionError, match="the CUDA step layout is"):
        assert_ran_on_cuda(warp)
    assert_ran_on_cuda(types.SimpleNamespace(backend="cuda", step_layout=cuda_step_layout("sum_lanes", "scan")))
    monkeypatch.setenv("SPHCORE_SORT", "lists")
    with pytest.raises(AssertionError, match="the CUDA step layout is"):
        assert_ran_on_cuda(types.SimpleNamespace(backend="cuda", step_layout=cuda_step_layout("sum_lanes", "scan")))
