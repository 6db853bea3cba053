#!/usr/bin/env bash
# On the device machine, in one call of about 7 minutes: what light-weight launches
# (kernels/types.hpp, Range and Teams) change on the GPU, the carried build `double` against
# `base` (the build before them; perf/gpu/collect_carry.sh build/cuda:double BASE_DIR:base).
#   1. the engine and silo suites of `double` (TEST_S each, default 80 s);
#   2. perf/regress over both builds, alternated, ROUNDS rounds (default 2);
#   3. 64 quasi-2D reference silos as one ensemble, ENS_S seconds per build (default 35),
#      base first;
#   4. the GPU's own time per kernel for one quasi-2D silo of `double` in flow (Nsight
#      Compute, gpu__time_duration, NCU_COUNT launches after NCU_SKIP; clocks left as found),
#      to set beside the step time seen from the host.
# Results: $OUT/launch.tar.gz, packed after every stage (stage 4: $OUT/kernel_time.tar.gz).
# usage (device): [TEST_S=80] [ROUNDS=2] [ENS_S=35] [NCU_SKIP=400000] [NCU_COUNT=40]
#   perf/gpu/run_launch_device.sh
. "$(dirname "$0")/device_env.sh"
timeout 30 $B/silodem info > "$out/info.txt" 2>&1
for t in engine silo; do
  ( time timeout -k 10 "${TEST_S:-80}" $B/silodem_${t}_tests ) > "$out/${t}_tests.txt" 2>&1
  echo "$t tests: exit $? $(grep -E '^\[  (PASSED|FAILED)' "$out/${t}_tests.txt" | tr '\n' ' ')"
  grep -A3 "FAILED \]" "$out/${t}_tests.txt" | head -8
done
pack launch
timeout -k 10 300 python3 perf/regress --builds .carry/base/bin "$B" --rounds "${ROUNDS:-2}" \
  > "$out/regress.txt" 2>&1
echo "regress: exit $?"
tail -8 "$out/regress.txt"
pack launch
common="--set protocol.avalanches=200 $SETTLE --progress json"
for build in base double; do
  timeout -k 30 -s TERM "${ENS_S:-35}" .carry/$build/bin/silodem run --overwrite --replicas 64 \
    --out /tmp/ens64_$build $common 2> "$out/ensemble_64_${build}.txt"
  echo "ensemble 64, $build: $(grep '^{' "$out/ensemble_64_${build}.txt" | tail -1)"
done
pack launch
# Stage 4 is run_kernel_time_device.sh at the default layout ($OUT/kernel_time.tar.gz).
SHAPES=0:1 NCU_SKIP=${NCU_SKIP:-400000} NCU_COUNT=${NCU_COUNT:-40} NCU_S=120 \
  bash "$(dirname "$0")/run_kernel_time_device.sh"
