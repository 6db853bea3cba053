#!/usr/bin/env bash
# On the device machine: all test suites of the CUDA build, the command-line checks (tiny silo
# with exact resume), and the two shipped silo scenes end to end. Results go to $OUT.
# SCENE_LIMIT_S caps each scene run (default 150 s) so one call stays inside the lease.
. "$(dirname "$0")/device_env.sh"
lim=${SCENE_LIMIT_S:-150}
for t in silodem_engine_tests silodem_stability_tests silodem_host_tests silodem_silo_tests; do
  $B/$t --gtest_brief=1 > "$out/$t.txt" 2>&1
  echo "$t: exit $? $(grep -E 'PASSED|FAILED' "$out/$t.txt" | tr '\n' ' ')"
  pack silo_device
done
for m in silo reproducible outputs blowup; do
  timeout 120 python3 tests/cli/check_cli.py $B/silodem "$PWD" /tmp/cli_$m $m > "$out/cli_$m.txt" 2>&1
  echo "cli $m: exit $? $(tail -1 "$out/cli_$m.txt")"
  pack silo_device
done
( time timeout $lim $B/silodem run --overwrite --out /tmp/q2d --progress json ) > "$out/quasi2d_run.txt" 2>&1
echo "quasi2d: exit $?"; tail -3 "$out/quasi2d_run.txt"; pack silo_device
cp /tmp/q2d/summary.json "$out/quasi2d_summary.json"; cp /tmp/q2d/avalanches.csv "$out/quasi2d_avalanches.csv"
( time timeout $lim $B/silodem run --overwrite silo/scenes/silo3d.toml --set protocol.avalanches=3 --out /tmp/s3d \
  --progress json ) > "$out/silo3d_run.txt" 2>&1
echo "silo3d: exit $?"; tail -3 "$out/silo3d_run.txt"
cp /tmp/s3d/summary.json "$out/silo3d_summary.json" 2>/dev/null
for n in ${GRAINS:-1000000}; do
  timeout 120 $B/silodem_bench_packing --grains "$n" --steps 2000 --settle-steps 15000 --repeat 3 \
    --profile > "$out/bench_$n.txt" 2>&1
  grep -E "^\{|pair_forces|gather_walls|kick_drift|check_health" "$out/bench_$n.txt"
done
pack silo_device
