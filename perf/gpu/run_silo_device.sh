#!/usr/bin/env bash
# On the device machine: all test suites of the CUDA build, the command-line checks (tiny silo
# with exact resume), and the two shipped silo scenes end to end. Results go to $OUT.
set -u
out=${OUT:-gpu-out}
mkdir -p "$out"
export LD_LIBRARY_PATH=$PWD/.carry/lib:${LD_LIBRARY_PATH:-}
B=.carry/bin
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
for t in silodem_engine_tests silodem_host_tests silodem_silo_tests; do
  $B/$t --gtest_brief=1 > "$out/$t.txt" 2>&1
  echo "$t: exit $? $(grep -E 'PASSED|FAILED' "$out/$t.txt" | tr '\n' ' ')"
done
for m in silo reproducible outputs; do
  python3 tests/cli/check_cli.py $B/silodem "$PWD" /tmp/cli_$m $m > "$out/cli_$m.txt" 2>&1
  echo "cli $m: exit $? $(tail -1 "$out/cli_$m.txt")"
done
( time $B/silodem run --out /tmp/q2d --progress json ) > "$out/quasi2d_run.txt" 2>&1
echo "quasi2d: exit $?"; tail -5 "$out/quasi2d_run.txt"
cp /tmp/q2d/summary.json "$out/quasi2d_summary.json"; cp /tmp/q2d/avalanches.csv "$out/quasi2d_avalanches.csv"
( time $B/silodem run silo/scenes/silo3d.toml --set protocol.avalanches=3 --out /tmp/s3d --progress json ) \
  > "$out/silo3d_run.txt" 2>&1
echo "silo3d: exit $?"; tail -5 "$out/silo3d_run.txt"
cp /tmp/s3d/summary.json "$out/silo3d_summary.json"; cp /tmp/s3d/avalanches.csv "$out/silo3d_avalanches.csv"
