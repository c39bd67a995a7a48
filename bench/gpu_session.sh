#!/usr/bin/env bash
# Everything a GPU lease should do, in one call (device time is scarce; a start costs minutes):
# build (via .gpu/setup.sh), the CUDA tests, the backend and stability benchmarks (appended to
# bench/RESULTS.md, which comes back under $OUT), and ncu profiles of 1M- and 1k-particle steps.
#   run(command="bash bench/gpu_session.sh <commit> [<baseline tree>]", carry=[".gpu", ...])
# The GPU machine has no git: pass the commit being measured as the first argument. A second
# argument names the source tree of an earlier version (e.g. `git archive <commit> cpp cuda python
# CMakeLists.txt pyproject.toml README.md | tar -x -C .baseline`, carried): it is built too and
# its CUDA timings are printed from the same lease, for before/after comparisons.
set -uo pipefail
export SPHCORE_GIT_COMMIT="${1:-unknown}"
out="${OUT:-/tmp/sphcore_out}"
mkdir -p "$out"
source .gpu/setup.sh >/dev/null || { echo "setup failed"; exit 3; }
status=0
python -m pytest -q -rs -m cuda tests/ -W ignore::RuntimeWarning -p no:cacheprovider 2>&1 | tee "$out/pytest_cuda.log" | tail -8 || status=1
if [ -n "${2:-}" ]; then
  python3 -m pip install -q --no-build-isolation --no-deps --target /tmp/baseline -Cbuild-dir=build/baseline \
    -Ccmake.define.CMAKE_CUDA_ARCHITECTURES=90 "$2" >/dev/null \
    && PYTHONPATH=/tmp/baseline:$PYTHONPATH python bench/backends.py --backends cuda --seconds 0.7 --no-append \
      2>&1 | tee "$out/baseline.log" | tail -9
fi
python bench/backends.py --seconds 0.7 --cpu-max 100000 2>&1 | tee "$out/backends.log" | tail -14
# SUM_LANES="8 16": the CUDA timings of builds with other SPHCORE_SUM_LANES, same lease
for lanes in ${SUM_LANES:-}; do
  python3 -m pip install -q --no-build-isolation --no-deps --target "/tmp/lanes$lanes" -Cbuild-dir="build/lanes$lanes" \
    -Ccmake.define.CMAKE_CUDA_ARCHITECTURES=90 -Ccmake.define.SPHCORE_SUM_LANES="$lanes" . >/dev/null \
    && PYTHONPATH="/tmp/lanes$lanes:$PYTHONPATH" python bench/backends.py --backends cuda --seconds 0.7 --no-append \
      2>&1 | tee "$out/lanes$lanes.log" | tail -7
done
python bench/stability.py --backends cuda 2>&1 | tee "$out/stability.log" | tail -3
cp bench/RESULTS.md "$out/RESULTS.md"
if command -v ncu >/dev/null; then
  timeout 240 ncu --launch-skip 150 --launch-count 12 --section SpeedOfLight --section Occupancy \
    --section WarpStateStats --section LaunchStats python bench/profile_step.py > "$out/ncu.txt" 2>&1
  timeout 120 ncu --launch-skip 150 --launch-count 12 --section SpeedOfLight python bench/profile_step.py 1000 \
    > "$out/ncu_1k.txt" 2>&1
  for f in ncu ncu_1k; do
    grep -E "^  [a-zA-Z_].*\(|Duration|Throughput|Achieved Occupancy|Registers Per|Stall" "$out/$f.txt" | cut -c1-100 | head -60
  done
fi
exit $status
