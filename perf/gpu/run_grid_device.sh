#!/usr/bin/env bash
# On the device machine: 64 quasi-2D reference silos as one ensemble (seeds 1-64, from the
# start) for RUN_S seconds (default 85) at each protocol.align_steps of ALIGNS, in that order
# (default "100 1 100": the shipped sweeps' grid, the exact protocol, the grid again, so a
# drift of the card shows), each with every carried build of BUILDS in turn (default
# "double"; see collect_carry.sh), then one silo alone, with the build `double` (BUILD), at
# each layout of SHAPES for ONE_S seconds (SHAPES=none: no single silo). The `double` build
# must be carried in any case (device_env.sh checks it).
# The ensemble's steady state (from its first progress sample with no member in fill or
# settle) is what perf/gpu/steady_state.py reads from the logs packed here.
# Results: $OUT/grid.tar.gz, packed after every run.
# usage (device): [ALIGNS="100 1 100"] [BUILDS="double"] [RUN_S=85] [SHAPES="64:8"]
#   [ONE_S=30]   (two builds: BUILDS="double before")
#   perf/gpu/run_grid_device.sh
. "$(dirname "$0")/device_env.sh"
k=0
for a in ${ALIGNS:-100 1 100}; do
  for b in ${BUILDS:-double}; do
    k=$((k + 1))
    if [ ! -x ".carry/$b/bin/silodem" ]; then
      echo "64 silos: no build .carry/$b/bin carried, left out"
      continue
    fi
    run_64_silos "$b" "${k}_${b}_align$a" "${RUN_S:-85}" --set protocol.align_steps="$a"
    pack grid
  done
done | tee "$out/runs.txt"
for s in ${SHAPES:-64:8}; do
  [ "$s" != none ] || continue
  rm -rf /tmp/grid_one
  timeout -k 20 -s TERM "${ONE_S:-30}" "$B/silodem" run --overwrite --out /tmp/grid_one \
    --set protocol.avalanches=200 $SETTLE --set run.device_block="${s%:*}" \
    --set run.gather_lanes="${s#*:}" --progress json 2> "$out/one_$s.txt"
  echo "one silo, layout $s: $(grep '^{' "$out/one_$s.txt" | tail -1)"
  pack grid
done | tee -a "$out/runs.txt"
pack grid
