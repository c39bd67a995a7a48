#!/usr/bin/env bash
# Everything a GPU lease should do, in one call (device time is scarce; a start costs minutes):
# build (via .gpu/setup.sh), the CUDA tests, the backend and stability benchmarks (appended to
# bench/RESULTS.md, which comes back under $OUT), and an ncu profile of one 1M-particle step.
#   run(command="bash bench/gpu_session.sh <commit>", carry=[".gpu"])
# The GPU machine has no git: pass the commit being measured as the first argument.
set -uo pipefail
export SPHCORE_GIT_COMMIT="${1:-unknown}"
out="${OUT:-/tmp/sphcore_out}"
mkdir -p "$out"
source .gpu/setup.sh >/dev/null || { echo "setup failed"; exit 3; }
status=0
python -m pytest -q -rs -m cuda tests/ -W ignore::RuntimeWarning -p no:cacheprovider 2>&1 | tee "$out/pytest_cuda.log" | tail -8 || status=1
python bench/backends.py --seconds 0.7 --cpu-max 100000 2>&1 | tee "$out/backends.log" | tail -14
python bench/stability.py --backends cuda 2>&1 | tee "$out/stability.log" | tail -3
cp bench/RESULTS.md "$out/RESULTS.md"
if command -v ncu >/dev/null; then
  timeout 240 ncu --launch-skip 150 --launch-count 12 --section SpeedOfLight --section Occupancy \
    --section WarpStateStats --section LaunchStats python bench/profile_step.py > "$out/ncu.txt" 2>&1
  grep -E "^  [a-zA-Z_].*\(|Duration|Throughput|Achieved Occupancy|Registers Per|Stall" "$out/ncu.txt" | cut -c1-100 | head -80
fi
exit $status
