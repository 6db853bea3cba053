#!/usr/bin/env bash
# On the device machine: the quasi-2D reference sweep (240 silos as one ensemble, as
# run_sweep_device.sh) for CAP_S seconds with each of RUNS, one after the other, a run being
# BUILD:ALIGN (a carried build, see collect_carry.sh, and its protocol.align_steps; none for a
# build older than the key). Every run starts from scratch. Packs the runs' logs, ensemble.json
# and progress samples into $OUT/align_device.tar.gz and prints each run's summary line.
# usage (device): [RUNS="base:none double:100"] [CAP_S=120] perf/gpu/run_align_device.sh
set -u
here=$(dirname "$0")
final=${OUT:-gpu-out}
mkdir -p "$final"
scratch=$(mktemp -d)
for run in ${RUNS:-base:none double:100}; do
  BUILD=${run%%:*} ALIGN=${run#*:} TAG="${run%%:*}_${run#*:}" OUT=$scratch CAP_S=${CAP_S:-120} \
    bash "$here/run_sweep_device.sh" | grep -E "^(runs|sweep exit|steps)|align"
  tar -C "$scratch" -czf "$final/align_device.tar.gz" .  # after each run: a cut-off keeps it
done
