#!/usr/bin/env bash
# Builds packages for the GPU machine here (Python 3.12, sm_90), so that a lease spends no device
# time compiling: bench/gpu_session.sh uses .gpu_builds/<name> when its stamp names the commit
# under test. Needs python3.12 with numpy, pybind11, scikit-build-core and cmeel-eigen.
#   bash bench/prebuild_gpu.sh main              # HEAD (the working tree must be committed)
#   bash bench/prebuild_gpu.sh baseline <commit> # an earlier version
set -euo pipefail
cd "$(dirname "$0")/.."
name=${1:?name}; commit=${2:-HEAD}
py=${PYTHON312:-python3.12}
if [ "$commit" = HEAD ]; then
  [ -z "$(git status --porcelain --untracked-files=no)" ] || { echo "commit first: the stamp must name the code"; exit 2; }
fi
# always from the commit's own files: a build from the working tree would take up any edit made
# while it runs (the Python files are copied at its end)
src=$(mktemp -d); git archive "$commit" | tar -x -C "$src"
stamp=$(git rev-parse --short "$commit")
rm -rf ".gpu_builds/$name"
# portable CPU code (the GPU machine's CPU is not this one), CUDA for Hopper
"$py" -m pip install -q --no-build-isolation --no-deps --target ".gpu_builds/$name" -Cbuild-dir="build/gpu_$name" \
  -Ccmake.define.CMAKE_CUDA_ARCHITECTURES=90 -Ccmake.define.SPHCORE_NATIVE=OFF \
  -Ccmake.define.CMAKE_CXX_FLAGS=-march=x86-64-v3 "$src"
echo "$stamp" > ".gpu_builds/$name/COMMIT"
echo "built .gpu_builds/$name at $stamp"
