import pytest

import sphcore


def pytest_collection_modifyitems(config, items):
    cuda = sphcore.backends()["cuda"]
    if cuda["usable"]:
        return
    reason = cuda["why"] if cuda["why"].startswith("no GPU") else f"no GPU usable: {cuda['why']}"
    skip = pytest.mark.skip(reason=reason)
    for item in items:
        if "cuda" in item.keywords:
            item.add_marker(skip)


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
