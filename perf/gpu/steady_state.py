#!/usr/bin/env python3
"""An ensemble's steady state from its --progress json log (stderr of `silodem run
--replicas N --progress json`): the rates between the first progress sample with no member
in fill or settle and the last sample, over compute and over wall time, with the members'
host turns and the ensemble's stops (advance calls) in that span.

usage: steady_state.py LOG [LOG...]
"""
import json
import sys


def samples(path):
    out = []
    with open(path) as f:
        for line in f:
            if not line.startswith("{"):
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                pass  # a last line cut off when the run was stopped at its cap
    return out


def steady(path):
    s = samples(path)
    if not s:
        return f"{path}: no progress samples"
    if "states" not in s[0]:
        return f"{path}: samples carry no states (a build before 0e1c35c)"
    busy = lambda p: p["states"].get("fill", 0) + p["states"].get("settle", 0)
    first = next((p for p in s if busy(p) == 0), None)
    last = s[-1]
    if first is None or first is last:
        return f"{path}: no steady span (members in fill or settle to the end)"
    d = lambda key: last[key] - first[key]
    dh = lambda key: last["host"][key] - first["host"][key]
    wall, compute = d("wall_seconds"), d("compute_seconds")
    if not (wall > 0 and compute > 0):
        return f"{path}: no time in the steady span ({wall} s wall, {compute} s compute)"
    ps, steps, calls = d("particle_steps"), d("steps"), dh("advance_calls")
    return (
        f"{path}: steady from {first['wall_seconds']:.1f} to {last['wall_seconds']:.1f} s wall: "
        f"{ps / compute:.3g} particle-steps/s over compute, {ps / wall:.3g} over wall; "
        f"turns {dh('turn_seconds'):.1f} s of {wall:.1f} s; {steps / wall:.0f} steps/s; "
        f"{calls} stops ({steps / max(calls, 1):.1f} steps each); "
        f"avalanches {first['avalanches']} -> {last['avalanches']}"
    )


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for p in sys.argv[1:]:
        print(steady(p))
