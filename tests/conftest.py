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
