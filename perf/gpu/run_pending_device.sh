#!/usr/bin/env bash
# On the device machine, in one call of under 10 minutes: what the CPU sessions left for the
# GPU. From a .carry with builds `double` (this tree) and `base` (an older commit), see
# collect_carry.sh:
#   1. issue 5's CUDA-against-OpenMP study: run_backend_ensemble.sh on CUDA, compared with the
#      OpenMP half kept in perf/backends/results/openmp (BACKEND_S, default 230 s; SEED0=133:
#      the second set of seeds, against results/openmp_seed133);
#   2. every test suite of the CUDA build (TEST_S each, default 100 s; TEST_S=auto gives each
#      suite its own cap: engine 80 s, stability 40 s, host 20 s, silo 100 s);
#   3. the quasi-2D sweep from the start without the grid and with it (grid 100), CAP_S each
#      (default 100 s; 0 skips it), as run_align_device.sh: with base if carried (a build
#      older than the grid), else with double at protocol.align_steps = 1 (the exact protocol,
#      byte for byte the build without the grid).
# A stage whose time is 0 is skipped. Results: $OUT/$PACK.tar.gz (PACK=pending unless set;
# stage 3 writes $OUT/align_device.tar.gz after each of its runs),
# packed after every stage, so a cut-off call keeps what ran.
# usage (device): [BACKEND_S=230] [TEST_S=100] [CAP_S=100] [PACK=pending] perf/gpu/run_pending_device.sh
. "$(dirname "$0")/device_env.sh"
timeout 30 $B/silodem info > "$out/info.txt" 2>&1
head -3 "$out/info.txt"
if [ "${BACKEND_S:-230}" != 0 ]; then
  rm -rf /tmp/be_gpu  # a warm machine may hold an earlier call's
  # The OpenMP half of the same seeds (SEED0, passed on to run_backend_ensemble.sh).
  ref=perf/backends/results/openmp
  [ "${SEED0:-101}" = 101 ] || ref=perf/backends/results/openmp_seed$SEED0
  ( time timeout -k 20 "${BACKEND_S:-230}" bash perf/backends/run_backend_ensemble.sh $B/silodem /tmp/be_gpu \
    ${BACKEND_AVALANCHES:-} ) > "$out/backend_run.txt" 2>&1
  echo "backend ensemble: exit $?"
  tail -3 "$out/backend_run.txt"
  python3 perf/backends/compare_backends.py "$ref" /tmp/be_gpu \
    > "$out/compare.txt" 2>&1
  cat "$out/compare.txt"
  mkdir -p "$out/be_gpu"
  # Checkpoints too: an unfinished replica's avalanches so far are only there.
  (cd /tmp/be_gpu && find . -name '*.json' -o -name '*.csv' -o -name checkpoint.h5 | tar -cf - -T -) |
    tar -C "$out/be_gpu" -xf -
  pack "${PACK:-pending}"
fi
declare -A suite_cap=([engine]=80 [stability]=40 [host]=20 [silo]=100)
for t in $([ "${TEST_S:-100}" = 0 ] || echo engine stability host silo); do
  cap=${TEST_S:-100}
  [ "$cap" != auto ] || cap=${suite_cap[$t]}
  # Every test's line in the log: a suite cut off by its cap shows where it was.
  ( time timeout -k 10 "$cap" $B/silodem_${t}_tests ) > "$out/${t}_tests.txt" 2>&1
  echo "$t tests: exit $? $(grep -E '^\[  (PASSED|FAILED)' "$out/${t}_tests.txt" | tr '\n' ' ')"
  grep -A3 "FAILED \]" "$out/${t}_tests.txt" | head -8
  pack "${PACK:-pending}"
done
if [ "${CAP_S:-100}" != 0 ]; then
  runs="double:1 double:100"
  [ ! -x .carry/base/bin/silodem ] || runs="base:none double:100"
  RUNS=$runs CAP_S=${CAP_S:-100} OUT=$final bash "$(dirname "$0")/run_align_device.sh"
fi
