#!/usr/bin/env bash
# On the device machine: the perturbation drive's calibration (issue 33, item 2) in calls of at
# most CAP_S seconds (default 560), each resuming on a warm machine where the last stopped.
#   1. silo/studies/drive_table.toml (kappa = 30 ... 1000 and kinematic, 50 avalanches a cell);
#   2. once it is complete, kappa from it (silo/studies/choose_kappa.py), then
#      silo/studies/drive_choice.toml at that kappa (200 avalanches a cell).
# Brings back each study's archive (run_study_device.sh) and its table as JSON.
set -u
here=$(dirname "$0")
t0=$SECONDS
cap=${CAP_S:-560}
extra="$*"
commit=${COMMIT:-$(git rev-parse HEAD 2> /dev/null || echo unknown)}
card=$(nvidia-smi --query-gpu=name --format=csv,noheader 2> /dev/null | head -1)
table=${TABLE:-silo/studies/drive_table.toml}
choice=${CHOICE:-silo/studies/drive_choice.toml}
tname=$(basename "$table" .toml)
cname=$(basename "$choice" .toml)
final=${OUT:-gpu-out}
mkdir -p "$final"
summarize() {  # name study
  python3 silo/studies/summarize_drive.py "/tmp/study_$1" --record "$final/$1.json" \
    --card "${card:-cpu}" --commit "$commit" \
    --command "STUDY=$2 bash perf/gpu/run_study_device.sh $extra"
}
STUDY=$table CAP_S=$((cap - (SECONDS - t0))) bash "$here/run_study_device.sh" "$@"
rc=$?
summarize "$tname" "$table"
[ $rc -eq 0 ] || { echo "$tname not complete (exit $rc): run this again"; exit 0; }
kappa=$(python3 silo/studies/choose_kappa.py "$final/$tname.json") ||
  { echo "no kappa passes: $cname not run"; exit 0; }
echo "chosen kappa: $kappa"
mkdir -p /tmp/choice
sed -e "s/\"force_limited\", 30\]/\"force_limited\", $kappa]/g" "$choice" > "/tmp/choice/$cname.toml"
left=$((cap - (SECONDS - t0) - 15))
[ $left -gt 60 ] || { echo "no time left for $cname: run this again"; exit 0; }
STUDY=/tmp/choice/$cname.toml CAP_S=$left bash "$here/run_study_device.sh" "$@"
rc=$?
summarize "$cname" "/tmp/choice/$cname.toml"
[ $rc -eq 0 ] && echo "$cname complete" || echo "$cname not complete (exit $rc): run this again"
