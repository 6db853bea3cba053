#!/usr/bin/env bash
# On the device machine, one call of about 6 minutes: run.kick_drift = "auto" (fused up to
# kFusedGrainsMax grains on a GPU, the two passes apart beyond) and the fill's allocations
# (grown_extent, the kept upload stage), against the build before them (BEFORE, default
# "before": carried as .carry/before/bin).
#   1. the CUDA test suites of the carried build (engine, stability, host, silo; capped);
#   2. packings of SIZES grains (default 16 000 and 128 000), fused against apart;
#   3. 64 quasi-2D silos for RUN_S seconds (default 25), the runs named in RUNS (default all
#      four): this build's "auto" (apart beyond kFusedGrainsMax), fused, the build before
#      (fused, allocating per batch), and "auto" again.
# Results: $OUT/fusion.tar.gz, packed after every stage.
# usage (device): [TESTS="engine:150 ..."] [SIZES="16000 128000"] [ROUNDS=2] [RUN_S=25]
#   [RUNS="auto fused before auto_again"] [AGAIN=0: RUNS' default without auto_again]
#   perf/gpu/run_fusion_device.sh
. "$(dirname "$0")/device_env.sh"
runs=${RUNS:-auto fused before$([ "${AGAIN:-1}" = 0 ] || echo " auto_again")}
for r in $runs; do
  case $r in
    auto | auto_again | fused | before) ;;
    *) echo "run_fusion_device: RUNS holds '$r'; allowed: auto fused before auto_again" >&2; exit 2 ;;
  esac
done
for t in ${TESTS:-engine:150 stability:40 host:120 silo:90}; do
  ( time timeout -k 10 "${t#*:}" $B/silodem_${t%:*}_tests --gtest_brief=1 ) > "$out/tests_${t%:*}.txt" 2>&1
  echo "${t%:*} tests: exit $? $(grep -E '^\[  (PASSED|FAILED)' "$out/tests_${t%:*}.txt" | tr '\n' ' ') $(grep real "$out/tests_${t%:*}.txt")"
  pack fusion
done
bench() {  # grains steps [options]: the median particle-steps/s and whether it fused
  timeout -k 10 60 $B/silodem_bench_packing --grains "$1" --steps "$2" --settle-steps 15000 \
    --repeat 3 "${@:3}" 2>&1 | grep '^{' | grep -o '"median[^,]*\|"fused[^,}]*' | tr '\n' ' '
}
for n in ${SIZES:-16000 128000}; do
  for round in $(seq "${ROUNDS:-2}"); do
    for f in --fused --unfused; do echo "$n grains $f, round $round: $(bench $n 4000 $f)"; done
  done
done | tee "$out/packing.txt"
pack fusion
run_s=${RUN_S:-25}
one() { run_64_silos "$1" "$2" "$run_s" "${@:3}"; }  # build tag [options]
for r in $runs; do
  case $r in
    auto | auto_again) one double "$r" ;;
    fused) one double fused --set run.kick_drift=fused ;;
    before)
      if [ -x ".carry/${BEFORE:-before}/bin/silodem" ]; then
        one "${BEFORE:-before}" before
      else
        echo "before: no build .carry/${BEFORE:-before}/bin carried, left out"
      fi ;;
  esac
done | tee "$out/runs.txt"
pack fusion
