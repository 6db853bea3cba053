#!/usr/bin/env bash
# On the device machine: a sweep (STUDY, a sweep file) as one GPU ensemble for at most CAP_S
# seconds (default 500), into DIR (default /tmp/study_<name>). A warm machine keeps DIR, so the
# same call again resumes the sweep where the cap stopped it. Extra silodem options: $@.
# Exits with the sweep's status. Brings back the log, points.csv, every run's avalanches.csv and ensemble.json (one archive).
. "$(dirname "$0")/device_env.sh"
study=${STUDY:?set STUDY to a sweep file}
name=$(basename "$study" .toml)
dir=${DIR:-/tmp/study_$name}
spec=/tmp/$name.toml
# The sweep's base path is relative to the sweep file: make it absolute for the copy.
sed -e "s#^base = \"\.\./#base = \"$PWD/silo/#" "$study" > "$spec"
n=$($B/silodem sweep "$spec" --dry-run | sed -n 's/.* = \([0-9]*\) runs.*/\1/p')
echo "$name: $n runs, into $dir"
( time timeout -k 30 -s TERM "${CAP_S:-500}" $B/silodem sweep "$spec" --out "$dir" --ensemble "$n" \
    --jobs 1 --checkpoint-every 60 "$@" ) >> "$out/log.txt" 2>&1
rc=$?
echo "sweep exit: $rc"; tail -5 "$out/log.txt"
cp "$dir/points.csv" "$out/" 2> /dev/null
( cd "$dir" && find . -name avalanches.csv -o -name ensemble.json -o -name summary.json \
    -o -name blowup.json | tar -cf - -T - ) | tar -C "$out" -xf -
pack "study_$name"
exit $rc
