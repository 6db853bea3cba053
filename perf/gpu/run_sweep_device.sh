#!/usr/bin/env bash
# On the device machine: the shipped quasi-2D reference sweep as ensembles, capped in wall time
# (CAP_S, default 420 s). REPLICAS per point (default 8) share the 200 avalanches of a point
# (AVALANCHES = 200 / REPLICAS each), so the points' serial avalanche chains run in parallel.
# At the cap the ensemble checkpoints; DIR/points/*/r*/ensemble.json then says, per member,
# how far it got (state, avalanches_counted, own_simulated_time), from which perf/RESULTS.md
# extrapolates the whole sweep. G_TO and G_COUNT restrict the gravity axis (G_TO=98 G_COUNT=3:
# the three lowest of its five values). TAG names this run's outputs (sweep_TAG_*), so that
# runs of two builds (BUILD=...) can follow each other in one call. ALIGN sets the sweep's
# protocol.align_steps (none: drops the key, for a build older than it). BALANCE="4 4 6 8 12
# 16" gives the orifice axis those replicas per value, sharing 200 avalanches per point
# (sweep.avalanches_per_point), in place of REPLICAS x AVALANCHES.
. "$(dirname "$0")/device_env.sh"
reps=${REPLICAS:-8}
aval=${AVALANCHES:-$((200 / reps))}
tag=${TAG:+_$TAG}
sweep=/tmp/q2d_sweep$tag.toml
dir=/tmp/q2d$tag
sed -e "s/^replicas = .*/replicas = $reps/" -e "s/\"protocol.avalanches\" = .*/\"protocol.avalanches\" = $aval/" \
  -e "s#^base = \"#base = \"$PWD/silo/sweeps/#" \
  -e "s/^to = 980/to = ${G_TO:-980}/" -e "s/^count = 5/count = ${G_COUNT:-5}/" \
  silo/sweeps/quasi2d_reference.toml > $sweep
case ${ALIGN:-} in
  none) sed -i '/"protocol.align_steps"/d' $sweep ;;
  ?*) sed -i "s/^\"protocol.align_steps\" = .*/\"protocol.align_steps\" = $ALIGN/" $sweep ;;
esac
if [ -n "${BALANCE:-}" ]; then
  sed -i -e '/"protocol.avalanches" = /d' -e "s/^replicas = .*/avalanches_per_point = 200/" \
    -e "/^values = \[0.015/a replicas = [$(echo $BALANCE | tr ' ' ',')]" $sweep
fi
grep -E "^(base|replicas|to|count|avalanches_per_point)|avalanches|align" $sweep
rm -rf "$dir"  # a warm machine keeps /tmp: the sweep would resume an earlier call's
n=$($B/silodem sweep $sweep --dry-run | sed -n 's/.* = \([0-9]*\) runs.*/\1/p')
echo "runs: $n"
# Where the ensemble stands every SAMPLE_S seconds: rates between samples show the phases.
( while sleep "${SAMPLE_S:-20}"; do
    cat "$dir/points/p0000/r0/progress.json" 2> /dev/null && echo
  done ) > "$final/sweep${tag}_progress.jsonl" &
sampler=$!
( time timeout -k 30 -s TERM ${CAP_S:-420} $B/silodem sweep $sweep --out $dir --ensemble "$n" --jobs 1 \
  --checkpoint-every 100000 --set protocol.settle_kinetic_energy=${SETTLE_J:-1e-6} ) > "$final/sweep${tag}_log.txt" 2>&1
status=$?
kill $sampler 2> /dev/null
echo "sweep exit: $status"; tail -4 "$final/sweep${tag}_log.txt"
cp $dir/points/p0000/r0/ensemble.json "$final/sweep${tag}_ensemble.json" 2>/dev/null
cp $dir/points.csv "$final/sweep${tag}_points.csv" 2>/dev/null
python3 - "$final/sweep${tag}_ensemble.json" <<'PY' || true
import json, sys
e = json.load(open(sys.argv[1]))
h = e.get("host", {})
print("steps", e["steps"], "wall", round(e["wall_seconds"], 1), "compute", round(e["compute_seconds"], 1),
      "particle-steps/s over compute %.3g" % e["particle_steps_per_second"],
      "over wall %.3g" % (e["particle_steps"] / e["wall_seconds"]), "host", h)
PY
