#!/usr/bin/env bash
# Same-lease comparison of several builds on the GPU machine (device time is scarce: one call).
# Each build is a source tree under .baseline_variants/<name> (ignored by git; make one with
#   mkdir -p .baseline_variants/NAME && git archive COMMIT cpp cuda python shaders CMakeLists.txt \
#     pyproject.toml README.md | tar -x -C .baseline_variants/NAME
# then edit it; DEFINES_NAME="SPHCORE_SUM_LANES=8 ..." adds CMake definitions to the build of
# NAME). All are built on the device in parallel (those named in PREBUILT are copied from
# .gpu_builds/NAME, which bench/prebuild_gpu.sh builds here: carry it too), then: the CUDA tests of TESTS, the
# backend benchmark of every build twice (the second round in reverse order), the pressure
# solvers of PRESSURE, the SM clock and power nvidia-smi reads while the 1M block of each build in
# CLOCKS runs for ~10 s (bench/NOTES.md, "Next for 1M": does the sustained step run at the clocks
# of ncu's short replays?), each layout of LAYOUTS ("build:threads ...", SPHCORE_THREADS_PER_PARTICLE
# forced) at LAYOUT_SIZES, and ncu's per-kernel durations of NCU at NCU_N particles (NCU_SKIP
# launches skipped, 150 unless set), and for each build of SOURCE ncu's warp-state samples of each
# SASS instruction of the seed cube's kernels (or with SOURCE_N those of the block of SOURCE_N
# particles; SOURCE_SKIP launches skipped, 60 unless set; logs/source_<build>.csv, and .txt for the
# stall reasons). Nothing is
# appended to RESULTS.md (the builds have no commit of their own); every log comes back in
# $OUT/lease.tgz, re-packed after each phase, so a call cut short still returns what it did.
#   run(command="BUILDS='a b' TESTS=b PRESSURE='a b' bash bench/gpu_compare.sh",
#       carry=[".gpu", ".baseline_variants"])
set -uo pipefail
out="${OUT:-/tmp/sphcore_out}"; mkdir -p "$out/logs"
pack() { tar -czf "$out/lease.tgz.tmp" -C "$out" logs && mv "$out/lease.tgz.tmp" "$out/lease.tgz"; }
builds=${BUILDS:?BUILDS: names of trees under .baseline_variants}
export SPHCORE_SKIP_BUILD=1  # .gpu/setup.sh: the wheels and EGL only; the trees are built below
source .gpu/setup.sh > "$out/logs/setup.log" 2>&1 || { cat "$out/logs/setup.log"; exit 3; }
tail -1 "$out/logs/setup.log"
build() {
  if [[ " ${PREBUILT:-} " == *" $1 "* ]]; then  # built here by bench/prebuild_gpu.sh: no device time
    rm -rf "/tmp/$1" && cp -r ".gpu_builds/$1" "/tmp/$1"
    echo "build $1 prebuilt at $(cat ".gpu_builds/$1/COMMIT") (${SECONDS}s)" | tee "$out/logs/build_$1.log"
    return
  fi
  local defines="DEFINES_$1" d args=()
  for d in ${!defines:-}; do args+=("-Ccmake.define.$d"); done
  CMAKE_BUILD_PARALLEL_LEVEL=4 python3 -m pip install -q --no-build-isolation --no-deps --target "/tmp/$1" \
    -Cbuild-dir="build/$1" -Ccmake.define.CMAKE_CUDA_ARCHITECTURES=90 "${args[@]}" ".baseline_variants/$1" \
    > "$out/logs/build_$1.log" 2>&1
  echo "build $1 rc=$? at ${SECONDS}s" | tee -a "$out/logs/build_$1.log"
}
for v in $builds; do build "$v" & done; wait
pack
with() { local b=$1; shift; PYTHONPATH="/tmp/$b:$PYTHONPATH" "$@"; }
tests() {  # SPHCORE_REQUIRE_CUDA=1: a CUDA test that cannot run here fails with the cause (tests/conftest.py)
  SPHCORE_REQUIRE_CUDA=1 with "$1" python -m pytest -q -rs -m cuda tests/ -W ignore::RuntimeWarning -p no:cacheprovider > "$out/logs/pytest_$1.log" 2>&1
  local rc=$?
  echo "pytest $1 rc=$rc: $(tail -1 "$out/logs/pytest_$1.log") at ${SECONDS}s"; pack
  return $rc
}
backends() {  # the ms/step column of each size
  with "$1" python bench/backends.py --backends cuda --seconds 0.3 --no-append > "$out/logs/backends_$1_$2.log" 2>&1
  echo "backends $1 #$2 at ${SECONDS}s"
  grep "^| cuda" "$out/logs/backends_$1_$2.log" | awk -F'|' '{printf "%s %s |", $6, $7} END {print ""}'; pack
}
pressure() {
  with "$1" python bench/pressure_solver.py --backends cuda --no-append > "$out/logs/pressure_$1.log" 2>&1
  echo "pressure $1 at ${SECONDS}s"
  grep "^| cuda" "$out/logs/pressure_$1.log" | awk -F'|' '{printf "%s %s |", $4, $7} END {print ""}'; pack
}
clocks() {  # nvidia-smi every 100 ms while the 1M block runs ~10 s; the busy samples' SM clock
  nvidia-smi --query-gpu=timestamp,clocks.sm,clocks.mem,power.draw,temperature.gpu,utilization.gpu \
    --format=csv,noheader,nounits -lms 100 > "$out/logs/clocks_$1.csv" 2>&1 &
  local smi=$!
  with "$1" python bench/backends.py --backends cuda --sizes 1000000 --seconds 10 --no-append > "$out/logs/clocks_bench_$1.log" 2>&1
  nvidia-smi -q -d PERFORMANCE > "$out/logs/clocks_reasons_$1.txt" 2>&1
  kill "$smi"
  echo "clocks $1 at ${SECONDS}s: $(awk -F'|' '/^\| cuda/ && $6 ~ /1,000,000/ {print $7}' "$out/logs/clocks_bench_$1.log") ms/step;" \
    "SM MHz min/median/max and most W while busy:" \
    "$(awk -F', ' '$6 > 50 {print $2, $4}' "$out/logs/clocks_$1.csv" | sort -n |
       awk '{c[NR] = $1; if ($2 > w) w = $2} END {print c[1], c[int((NR + 1) / 2)], c[NR], w}')"
  pack
}
layout() {  # the ms/step column of each size, with build:threads's layout forced
  local b=${1%%:*} tpp=${1##*:}
  SPHCORE_THREADS_PER_PARTICLE=$tpp with "$b" python bench/backends.py --backends cuda --seconds 0.3 --no-append \
    --sizes "${LAYOUT_SIZES:-1000,10000,40000,100000}" > "$out/logs/layout_${b}_$tpp.log" 2>&1
  echo "layout $b threads $tpp at ${SECONDS}s"
  grep "^| cuda" "$out/logs/layout_${b}_$tpp.log" | awk -F'|' '{printf "%s %s |", $6, $7} END {print ""}'; pack
}
# Steps for ncu to skip $1 launches and profile $2: a step is at least 3 launches (the seed cube's;
# 40 steps of it were fewer than the 150 skipped, log 30), and 10 more.
steps_for() { echo $(( ($1 + $2) / 3 + 10 )); }
profile() {  # each kernel's duration and registers, NCU_N particles
  [ "$SECONDS" -lt "${NCU_BEFORE:-450}" ] || { echo "ncu $1 skipped (NCU_BEFORE)"; return 0; }
  with "$1" timeout 100 ncu --clock-control none --launch-skip "${NCU_SKIP:-150}" --launch-count 12 --section SpeedOfLight --section LaunchStats \
    python bench/profile_step.py "${NCU_N:-1000000}" cuda "$(steps_for "${NCU_SKIP:-150}" 12)" > "$out/logs/ncu_$1.txt" 2>&1
  echo "ncu $1 at ${SECONDS}s"
  grep -E "^  [a-zA-Z_].*\(|^    Duration|Registers Per Thread" "$out/logs/ncu_$1.txt" | cut -c1-90 | head -40; pack
}
source_profile() {  # where the kernels spend their time, per SASS instruction: the seed cube's, or
  # with SOURCE_N the block of that many particles
  local rep="$out/logs/source_$1" n=${SOURCE_N:-1000} scene=
  [ "$n" = 1000 ] && scene=seed_cube
  with "$1" timeout 300 ncu --clock-control none --cache-control none --launch-skip "${SOURCE_SKIP:-60}" --launch-count 9 \
    --section WarpStateStats --section SourceCounters -o "$rep" \
    python bench/profile_step.py "$n" cuda "$(steps_for "${SOURCE_SKIP:-60}" 9)" $scene > "$rep.log" 2>&1
  ncu -i "$rep.ncu-rep" --page source --csv --print-source sass > "$rep.csv" 2>&1
  ncu -i "$rep.ncu-rep" --page details > "$rep.txt" 2>&1
  echo "source $1 at ${SECONDS}s: $(wc -l < "$rep.csv") lines"; pack
}
status=0
for v in ${TESTS:-}; do tests "$v" || status=1; done
for v in $builds; do backends "$v" 1; done
for v in $(echo "$builds" | tr ' ' '\n' | tac); do backends "$v" 2; done
for v in ${LAYOUTS:-}; do layout "$v"; done
for v in ${PRESSURE:-}; do pressure "$v"; done
for v in ${CLOCKS:-}; do clocks "$v"; done
for v in ${NCU:-}; do profile "$v"; done
for v in ${SOURCE:-}; do source_profile "$v"; done
echo "done at ${SECONDS}s"
exit $status
