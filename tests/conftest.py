import pytest

from helpers import REQUIRE_CUDA, cuda_required, cuda_skip_reason

# Read once a run: whether SPHCORE_REQUIRE_CUDA=1 asks the CUDA tests to run, and why they cannot
# (None: they can)
_REQUIRED = pytest.StashKey[bool]()
_REASON = pytest.StashKey["str | None"]()


def pytest_configure(config):
    try:
        config.stash[_REQUIRED] = cuda_required()
    except ValueError as e:
        raise pytest.UsageError(str(e)) from None
    config.stash[_REASON] = cuda_skip_reason()


def pytest_report_header(config):
    reason = config.stash[_REASON]
    state = "CUDA is usable" if reason is None else f"CUDA cannot run here ({reason})"
    if config.stash[_REQUIRED]:
        return f"sphcore: {state}; {REQUIRE_CUDA}=1: a CUDA test that cannot run fails"
    return f"sphcore: {state}; a CUDA test that cannot run is skipped ({REQUIRE_CUDA}=1 fails it)"


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """A test marked cuda where CUDA cannot run: skipped with the cause, or with SPHCORE_REQUIRE_CUDA=1
    failed with it (before its fixtures, which may need the device)."""
    if "cuda" not in item.keywords:
        return
    reason = item.config.stash[_REASON]
    if reason is None:
        return
    if item.config.stash[_REQUIRED]:
        pytest.fail(f"{REQUIRE_CUDA}=1, but CUDA cannot run here: {reason}", pytrace=False)
    pytest.skip(reason)


@pytest.fixture(scope="module")
def ctx():
    """A headless OpenGL context for the renderer's tests (skipped where none can be made)."""
    from sphcore import render

    try:
        c = render.create_context()
    except render.RenderUnavailable as e:
        pytest.skip(f"no OpenGL context: {e}")
    yield c
    c.release()
