#!/usr/bin/env bash
# The whole test suite from a fresh checkout: the system packages the renderer tests need
# (Mesa's EGL/llvmpipe, Xvfb), a build and install of sphcore with its C++ unit tests, then
# ctest (the compiled unit tests) and pytest. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
export DEBIAN_FRONTEND=noninteractive
need=()
command -v xvfb-run >/dev/null || need+=(xvfb xauth)
[ -e /usr/share/glvnd/egl_vendor.d/50_mesa.json ] || need+=(libegl1 libegl-mesa0 libgl1-mesa-dri libglx-mesa0)
if [ ${#need[@]} -gt 0 ] && command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
  apt-get update -qq && apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi
python3 -m pip install -q --disable-pip-version-check scikit-build-core pybind11 cmeel-eigen
python3 -m pip install -q --disable-pip-version-check --no-build-isolation \
  -Cbuild-dir=build/tests -Ccmake.define.SPHCORE_BUILD_TESTS=ON ".[test]"
python3 -c "import sphcore; print('sphcore build:', sphcore.build_info())"
ctest --test-dir build/tests --output-on-failure
python3 -m pytest -q -rs "$@"
