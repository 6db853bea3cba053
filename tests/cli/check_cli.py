#!/usr/bin/env python3
"""End-to-end checks of the silodem command line.

usage: check_cli.py SILODEM SOURCE_DIR WORK_DIR {outputs|bad_input|info|reproducible|silo|blowup|accuracy|analysis|sweep}

outputs:   a short run of the example hopper; summary.json, particles.h5 (read with h5py)
           and particles.xdmf (every data path it names exists in the HDF5 file).
bad_input: each malformed scene exits with status 2, names the key and the allowed range,
           and leaves no summary.json behind.
info:      `silodem info` names the Kokkos version, its origin, the shipped files and the
           default execution space.
reproducible: 1 and 2 threads give bitwise identical grains.
silo:      a tiny silo through the whole protocol; interrupted and resumed, it gives the same
           avalanche list; silo input errors.
ensemble:  three tiny silos as one ensemble give each the avalanches it gives alone
sweep:     a two-point sweep of the tiny silo: tables match the runs; killed and rerun, it
           resumes exactly.
analysis:  `silodem fit` recovers A and B from exact points; `convert-jn` as in SPEC 5;
           `silodem plot` of those points marks every literature material on the Pi3 strip
           (its sidecar JSON), from a --materials table, or none when the table is missing.
accuracy:  `silodem accuracy --quick` writes accuracy.csv (every case at every setting),
           recommended.json and accuracy.png; at the finest step the micro cases meet theory.
blowup:    a forced step far above the stability limit stops with status 4, a message that
           names the step, the grains and the fix, and the state of that step in blowup.h5.
"""
import json
import math
import os
import resource
import shutil
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET

silodem, source, work, mode = sys.argv[1:5]
example = os.path.join(source, "silo", "examples", "hopper.toml")
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
        print("FAIL:", what)


def run(args, out=None):
    cmd = [silodem] + args + (["--out", out] if out else [])
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


def resume(d):
    return subprocess.run([silodem, "resume", d, "--quiet"], capture_output=True, text=True, timeout=600)


def outputs():
    import h5py  # Debian's python3-h5py

    out = os.path.join(work, "good")
    shutil.rmtree(out, ignore_errors=True)
    r = run(["run", example, "--quiet", "--set", "run.duration=0.02",
             "--set", "output.snapshot_every=0.01"], out)
    check(r.returncode == 0, f"good run exited {r.returncode}: {r.stderr}")
    summary = json.load(open(os.path.join(out, "summary.json")))
    for key in ["steps", "simulated_time", "wall_seconds", "particle_steps_per_second",
                "backend", "timestep", "rayleigh_time", "host_instruction_set"]:
        check(key in summary, f"summary.json lacks {key}")
    check(summary["complete"] is True, "summary not marked complete")
    check(abs(summary["simulated_time"] - 0.02) <= summary["timestep"], "simulated time")
    check(summary["steps"] * summary["timestep"] >= 0.02 - 1e-12, "steps x timestep")
    with h5py.File(os.path.join(out, "particles.h5"), "r") as f:
        snaps = sorted(f["snapshots"].keys(), key=int)
        check(snaps == ["0", "1", "2"], f"snapshots {snaps}")
        g = f["snapshots/2"]
        n = g["id"].shape[0]
        check(n == 300, f"grain count {n}")
        for name, shape in [("position", (n, 3)), ("velocity", (n, 3)),
                            ("angular_velocity", (n, 3)), ("radius", (n,))]:
            check(g[name].shape == shape, f"{name} shape {g[name].shape}")
        check(abs(g.attrs["time"] - summary["simulated_time"]) < 1e-12, "time attribute")
        ids = list(g["id"][:])
        check(ids == sorted(ids), "grains not ordered by id")
        # The grains fall under gravity from rest-ish: the mean height must drop.
        z0 = f["snapshots/0/position"][:, 2].mean()
        z2 = g["position"][:, 2].mean()
        check(z2 < z0, f"mean height did not drop: {z0} -> {z2}")
        tree = ET.parse(os.path.join(out, "particles.xdmf"))
        items = [e.text.strip() for e in tree.iter("DataItem")]
        check(len(items) == 3 * 5, f"xdmf has {len(items)} data items")
        for it in items:
            fname, path = it.split(":", 1)
            check(fname == "particles.h5" and path in f, f"xdmf points at missing {it}")
        final = g["position"][:]
    # The directory keeps the scene it ran, --set applied: run from anywhere, it is that run.
    again = os.path.join(work, "good_again")
    shutil.rmtree(again, ignore_errors=True)
    check(summary["outputs"].get("scene") == "scene.toml", f"summary outputs: {summary['outputs']}")
    r = run(["run", os.path.join(out, "scene.toml"), "--quiet"], again)
    check(r.returncode == 0, f"run of the kept scene.toml: {r.returncode} {r.stderr}")
    with h5py.File(os.path.join(again, "particles.h5"), "r") as f:
        last = max(f["snapshots"].keys(), key=int)
        check((f[f"snapshots/{last}/position"][:] == final).all(), "the kept scene ran otherwise")
    # A second run into the first's directory is refused, and leaves it as it was.
    r = run(["run", example, "--quiet"], out)
    check(r.returncode == 2 and "holds an earlier run (summary.json)" in r.stderr and "--overwrite" in r.stderr
          and os.path.exists(os.path.join(out, "summary.json")), f"run over a run: {r.returncode} {r.stderr}")
    # An --out that is a file is refused before anything runs.
    afile = os.path.join(work, "a_file")
    open(afile, "w").close()
    for cmd in (["run", example, "--quiet"], ["sweep", os.path.join(source, "silo", "sweeps", "quasi2d_reference.toml")]):
        r = run(cmd, afile)
        check(r.returncode == 2 and "exists and is not a directory" in r.stderr, f"{cmd[0]} --out a file: {r.returncode} {r.stderr}")


BAD = [
    # (description, extra args, substrings the message must contain)
    ("unknown key", ["--set", "run.durtion=1"], ["run.durtion", "allowed keys"]),
    ("wrong type", ["--set", "run.duration=[1, 2]"], ["run.duration", "number"]),
    ("restitution", ["--set", "grain_material.restitution=1.5"], ["grain_material.restitution", "(0, 1]"]),
    ("negative skin", ["--set", "run.skin=-1"], ["run.skin", "[0, 10]"]),
    ("timestep too large", ["--set", "run.timestep=1e-3"], ["run.timestep", "force_timestep"]),
    ("bad override", ["--set", "nonsense"], ["key=value"]),
    ("check interval", ["--set", "stability.check_every=0"], ["stability.check_every", "[1, 1e6]"]),
    ("overlap limit", ["--set", "stability.max_overlap=3"], ["stability.max_overlap", "(0, 2]"]),
    ("energy jump", ["--set", "stability.energy_jump=0.5"], ["stability.energy_jump", "> 1"]),
]


def write_scene(name, grains_csv):
    d = os.path.join(work, name)
    shutil.rmtree(d, ignore_errors=True)
    os.makedirs(d)
    text = open(example).read()
    with open(os.path.join(d, "scene.toml"), "w") as f:
        f.write(text)
    with open(os.path.join(d, "hopper_grains.csv"), "w") as f:
        f.write("id,diameter,x,y,z,vx,vy,vz,wx,wy,wz\n" + grains_csv)
    return os.path.join(d, "scene.toml")


def bad_input():
    cases = [(desc, example, args, must) for desc, args, must in BAD]
    cases.append(("negative diameter",
                  write_scene("neg_d", "1,-0.01,0,0,0.05,0,0,0,0,0,0\n"), [], ["diameter", "> 0"]))
    cases.append(("overlapping grains",
                  write_scene("overlap", "1,0.01,0,0,0.05,0,0,0,0,0,0\n2,0.01,0.002,0,0.05,0,0,0,0,0,0\n"),
                  [], ["grains 1 and 2 overlap", "initial_overlap_tolerance"]))
    cases.append(("grain inside the cylinder",
                  write_scene("in_wall", "1,0.01,0.048,0,0.05,0,0,0,0,0,0\n"), [],
                  ["initial grain 1", "walls[0]", "initial_overlap_tolerance"]))
    cases.append(("grain inside the floor",
                  write_scene("in_floor", "1,0.01,0.03,0,0.002,0,0,0,0,0,0\n"), [],
                  ["initial grain 1", "walls[1]", "initial_overlap_tolerance"]))
    cases.append(("outside the domain",
                  write_scene("outside", "1,0.01,0.5,0,0.05,0,0,0,0,0,0\n"), [], ["grain 1", "outside the domain"]))
    for desc, scene, args, must in cases:
        out = os.path.join(work, "bad_out")
        shutil.rmtree(out, ignore_errors=True)
        r = run(["run", scene, "--quiet", "--set", "run.duration=0.001"] + args, out)
        check(r.returncode == 2, f"{desc}: exit status {r.returncode}, expected 2; stderr: {r.stderr}")
        for m in must:
            check(m in r.stderr, f"{desc}: message lacks '{m}': {r.stderr.strip()}")
        check(len(r.stderr.strip().splitlines()) == 1, f"{desc}: not one message: {r.stderr}")
        check(not os.path.exists(os.path.join(out, "summary.json")), f"{desc}: wrote summary.json")
        check(not os.path.exists(out), f"{desc}: created the output directory")
    # Command-line errors: exit status 2 with the option named, the bound readable.
    jn = os.path.join(work, "jn_bad.csv")
    open(jn, "w").write("J,N\n0.5,3\n")
    for args, must in [(["run", "--bogus"], "--bogus"),
                       (["run", "--replicas", "0"], "--replicas"),
                       (["run", "--checkpoint-every", "-1"], "--checkpoint-every: must be a finite number >= 0"),
                       (["fit", "points.csv", "--alpha", "nan"], "--alpha: must be a finite number > 0"),
                       (["run", example, "--stop-after-steps", "10"], "--stop-after-steps is for silo runs"),
                       (["convert-jn", "--csv", jn, "--J", "0.5"], "--J is for one value")]:
        out = os.path.join(work, "bad_cli")
        shutil.rmtree(out, ignore_errors=True)
        r = run(args + (["--out", out] if args[0] == "run" else []))
        check(r.returncode == 2 and must in r.stderr, f"{args}: exit {r.returncode}: {r.stderr}")
        check(len(r.stderr) < 400, f"{args}: a message of {len(r.stderr)} characters")
        check(not os.path.exists(out), f"{args}: created the output directory")
    # One value per --set: a scene file given after it stays the scene (here, its unknown key is
    # the error), where --set once took the file as a second override.
    out = os.path.join(work, "bad_cli")
    shutil.rmtree(out, ignore_errors=True)
    r = run(["run", "--quiet", "--set", "run.duration=0.001", example, "--set", "run.durtion=1"], out)
    check(r.returncode == 2 and "run.durtion" in r.stderr and "key=value" not in r.stderr,
          f"--set before the scene file: exit {r.returncode}: {r.stderr}")
    check(not os.path.exists(out), "--set before the scene file: created the output directory")
    r = run(["run", "--help"])
    check(r.returncode == 0 and "--replicas" in r.stdout and "Kokkos" not in r.stdout + r.stderr,
          f"run --help: exit {r.returncode}, Kokkos's banner or no options: {r.stdout[:300]}")
    # The same large step is run when forced.
    out = os.path.join(work, "forced")
    shutil.rmtree(out, ignore_errors=True)
    r = run(["run", example, "--quiet", "--set", "run.duration=0.002", "--set", "run.timestep=5e-5",
             "--set", "run.force_timestep=true"], out)
    check(r.returncode == 0, f"forced step refused: {r.stderr}")
    check(json.load(open(os.path.join(out, "summary.json")))["timestep_forced"] is True, "not marked forced")


def reproducible():
    """The same run with 1 and 2 threads gives bitwise the same grains: forces are summed per
    grain in a fixed order, whatever the thread count."""
    import h5py

    finals = []
    for threads in (1, 2):
        out = os.path.join(work, f"threads{threads}")
        shutil.rmtree(out, ignore_errors=True)
        env = dict(os.environ, OMP_NUM_THREADS=str(threads))
        r = subprocess.run([silodem, "run", example, "--quiet", "--set", "run.duration=0.05", "--out", out],
                           capture_output=True, text=True, env=env, timeout=600)
        check(r.returncode == 0, f"{threads} threads: {r.stderr}")
        with h5py.File(os.path.join(out, "particles.h5"), "r") as f:
            last = str(max(int(k) for k in f["snapshots"].keys()))
            g = f["snapshots"][last]
            finals.append((g["position"][:].tobytes(), g["velocity"][:].tobytes(),
                           g["angular_velocity"][:].tobytes()))
    check(finals[0] == finals[1], "1 and 2 threads differ")


tiny_silo = os.path.join(source, "tests", "cli", "tiny_silo.toml")


def silo():
    """A tiny silo runs the whole protocol; an interrupted and resumed run gives exactly the
    same avalanche list as an uninterrupted one; clog snapshots hold the contact network."""
    import h5py

    full = os.path.join(work, "full")
    shutil.rmtree(full, ignore_errors=True)
    r = run(["run", tiny_silo, "--quiet"], full)
    check(r.returncode == 0, f"tiny silo failed ({r.returncode}): {r.stderr}")
    s = json.load(open(os.path.join(full, "summary.json")))
    for key in ["pi2", "pi3", "mean_avalanche", "std_avalanche", "stderr_avalanche", "n_avalanches",
                "mean_flow_rate", "state_time", "steps", "particle_steps_per_second"]:
        check(key in s, f"summary lacks {key}")
    check(s["complete"] is True, f"not complete: {s.get('stop_reason')}")
    check(s["settled"] is True and "unsettled" not in s and s["settle_timeout"] == "stop",
          f"settle record of a pile that settled: {s.get('settled')}, {s.get('unsettled')}")
    check(s["settle_end_kinetic_energy"] < 1e-6, "settle_end_kinetic_energy above the threshold")
    check(s["n_avalanches"] == 4, f"n_avalanches {s['n_avalanches']}")
    check(s["grains"] == 200, "grain count changed")
    check(abs(s["pi2"] - 2.5) < 1e-12, "pi2")
    check(abs(s["pi3"] - 1500 * 98.1 * 0.01 / 1e8) < 1e-15, "pi3")
    for st in ["fill", "settle", "flow", "clog", "perturb", "relax"]:
        check(st in s["state_time"], f"state_time lacks {st}")
    check(abs(sum(s["state_time"].values()) - s["simulated_time"]) < 1e-9, "state times do not add up")
    check(s["perturb_drive"] == "kinematic" and s["perturb_max_force"] == 100,
          f"perturbation drive in the summary: {s.get('perturb_drive')} {s.get('perturb_max_force')}")
    rows = open(os.path.join(full, "avalanches.csv")).read().splitlines()
    check(rows[0] == "index,size,t_start,t_clog,duration,flow_rate,counted,perturb_max_overlap_r,"
          "perturb_max_force_weights,perturb_mean_rise_m", f"header {rows[0]}")
    check(len(rows) == 1 + 5, f"{len(rows) - 1} avalanches recorded, expected 5 (first not counted)")
    table = [dict(zip(rows[0].split(","), r.split(","))) for r in rows[1:]]
    check(table[0]["counted"] == "false" and all(r["counted"] == "true" for r in table[1:]),
          "counted column")
    sizes = [int(r["size"]) for r in table[1:]]
    mean = sum(sizes) / len(sizes)
    check(abs(s["mean_avalanche"] - mean) < 1e-9, "mean_avalanche does not match the CSV")
    # What each perturbation did, on the avalanche it started: none before the first. At 10 g the
    # kinematic drive loads contacts to a few hundred grain weights (perf/RESULTS.md), below the
    # blow-up watch's half radius; the region's grains rise, at most vz t_pert = 6 d.
    perturbed = ("perturb_max_overlap_r", "perturb_max_force_weights", "perturb_mean_rise_m")
    check(all(table[0][k] == "" for k in perturbed), f"the first avalanche has a perturbation: {rows[1]}")
    for r in table[1:]:
        o, f, z = (float(r[k]) for k in perturbed)
        check(0 < o < 0.5 and 1 < f < 1e5 and 0 < z <= 0.06 * (1 + 1e-9),
              f"avalanche {r['index']}: overlap {o} r, force {f} weights, rise {z} m")
    with h5py.File(os.path.join(full, "particles.h5"), "r") as f:
        snaps = sorted(f["snapshots"].keys(), key=int)
        # the settled pile and one per clog (5); the run ends at its last clog, whose snapshot
        # is the final state (not written twice)
        check(len(snaps) == 6, f"{len(snaps)} snapshots")
        steps = [int(f[f"snapshots/{k}"].attrs["step"]) for k in snaps]
        check(steps == sorted(set(steps)), f"snapshot steps not strictly increasing: {steps}")
        check(steps[-1] == s["steps"], f"the last snapshot is at step {steps[-1]}, the run ended at {s['steps']}")
        c = f["snapshots/1/contacts"]
        n = c["id_a"].shape[0]
        check(n > 100, f"{n} contacts in a clog snapshot")
        check(c["normal_force"].shape == (n, 3) and c["tangential_force"].shape == (n, 3), "contact shapes")
        check((c["id_b"][:] == -1).any(), "no wall contacts (id_b = -1) in the clog snapshot")

    # A settle that cannot end (threshold 1e-30 J) stops the run at settle_max_time, or with
    # protocol.settle_timeout = "open" opens the orifice there, says so, and records it.
    never = ["--set", "protocol.settle_kinetic_energy=1e-30", "--set", "protocol.settle_max_time=0.02",
             "--set", "protocol.avalanches=1"]
    stopped = os.path.join(work, "settle_stop")
    shutil.rmtree(stopped, ignore_errors=True)
    r = run(["run", tiny_silo, "--quiet"] + never, stopped)
    check(r.returncode != 0, "a settle past its cap did not stop the run")
    st = json.load(open(os.path.join(stopped, "summary.json")))
    check(st["complete"] is False and st["settled"] is False and "unsettled" not in st,
          f"summary of a run stopped in the settle: {st.get('settled')}, {st.get('stop_reason')}")
    check("protocol.settle_max_time = 0.02 s" in r.stderr and 'settle_timeout = "open"' in r.stderr,
          f"settle cap error: {r.stderr}")
    opened = os.path.join(work, "settle_open")
    shutil.rmtree(opened, ignore_errors=True)
    r = run(["run", tiny_silo, "--quiet", "--set", 'protocol.settle_timeout="open"'] + never, opened)
    check(r.returncode == 0, f"settle_timeout = open failed ({r.returncode}): {r.stderr}")
    check("warning: settle: the kinetic energy is still" in r.stderr and "opens anyway" in r.stderr,
          f"no warning for the unsettled opening: {r.stderr}")
    u = json.load(open(os.path.join(opened, "summary.json")))
    check(u["complete"] is True and u["n_avalanches"] == 1, f"unsettled run: {u.get('stop_reason')}")
    check(u["settled"] is False and u["settle_timeout"] == "open" and
          "settle_max_time = 0.02 s" in u["unsettled"], f"unsettled record: {u.get('unsettled')}")
    check(u["settle_end_kinetic_energy"] > 1e-30, "settle_end_kinetic_energy")
    # The opening comes at the first kinetic-energy check (every 0.01 s) at or past the cap.
    check(0.02 - 1e-9 <= u["state_time"]["settle"] <= 0.03 + 1e-9,
          f"settle lasted {u['state_time']['settle']} s")

    # Interrupted, then resumed: at step 45 000 (inside the first perturbation: t = 0.45 s) and
    # half-way through the run.
    a = open(os.path.join(full, "avalanches.csv")).read()

    def checkpoint_meta(d):
        with h5py.File(os.path.join(d, "checkpoint.h5"), "r") as f:
            return json.loads(f["meta"][()].tobytes().decode())

    for stop in (45000, s["steps"] // 2):
        part = os.path.join(work, f"resumed_{stop}")
        shutil.rmtree(part, ignore_errors=True)
        r = run(["run", tiny_silo, "--quiet", "--stop-after-steps", str(stop)], part)
        check(r.returncode == 0, f"stop-after-steps failed: {r.stderr}")
        check(os.path.exists(os.path.join(part, "checkpoint.h5")), "no checkpoint written")
        if stop == 45000:
            # In the middle of a perturbation, its record half taken: the resume must finish it.
            m = checkpoint_meta(part)
            check(m["protocol"]["state"] == 4 and "perturbation" in m["device"] and
                  m["engine"]["contact_peak"][0] > 0,
                  f"the stop at {stop} is not inside a perturbation: state {m['protocol']['state']}")
        check(not os.path.exists(os.path.join(part, "summary.json")), "an interrupted run wrote summary.json")
        # The avalanches so far are readable without the checkpoint: the head of the full list.
        so_far = open(os.path.join(part, "avalanches.csv")).read().splitlines()
        check(len(so_far) >= 1 and so_far == a.splitlines()[:len(so_far)],
              f"stopped at {stop}: avalanches.csv {so_far} is not the head of the full list")
        # As if killed well after its checkpoint: the snapshot file already holds what the run
        # wrote after it (here the whole uninterrupted series). The resume must drop those and
        # write them once.
        for ext in ("h5", "xdmf"):
            shutil.copy(os.path.join(full, f"particles.{ext}"), os.path.join(part, f"particles.{ext}"))
        # The first time, DIR/scene.toml edited by hand before the resume: the checkpoint's
        # scene goes on, says a warning naming the key, and takes the file's place.
        scene_file = os.path.join(part, "scene.toml")
        kept = open(scene_file).read()
        if stop == 45000:
            open(scene_file, "w").write(kept.replace("avalanches = ", "avalanches = 1", 1))
        r = resume(part)
        check(r.returncode == 0, f"resume failed: {r.stderr}")
        if stop == 45000:
            check("protocol.avalanches" in r.stderr and "scene.toml.replaced" in r.stderr and
                  os.path.exists(scene_file + ".replaced") and open(scene_file).read() == kept,
                  f"an edited scene.toml was not named and replaced: {r.stderr}")
        else:
            check("warning" not in r.stderr and not os.path.exists(scene_file + ".replaced"),
                  f"a plain resume warned about its scene.toml: {r.stderr}")
        b = open(os.path.join(part, "avalanches.csv")).read()
        check(a == b, f"resumed at {stop}: avalanche list differs from the uninterrupted one:\n" + a + "\n---\n" + b)
        s2 = json.load(open(os.path.join(part, "summary.json")))
        check(s2["steps"] == s["steps"], "step counts differ")
        check(stop <= s2.get("resumed_from_step", 0) < s["steps"] and "resumed_from_step" not in s,
              f"resumed_from_step {s2.get('resumed_from_step')} after a stop at {stop}")
        check(not os.path.exists(os.path.join(part, "checkpoint.h5")),
              f"resumed at {stop}: the finished run left its checkpoint")
        def series(d):
            with h5py.File(os.path.join(d, "particles.h5"), "r") as f:
                return [(int(f[f"snapshots/{k}"].attrs["step"]), float(f[f"snapshots/{k}"].attrs["time"]))
                        for k in sorted(f["snapshots"].keys(), key=int)]
        check(series(part) == series(full), f"resumed at {stop}: snapshots {series(part)} against {series(full)}")
        xdmf = open(os.path.join(part, "particles.xdmf")).read()
        check(xdmf.count("<Time ") == len(series(full)), f"resumed at {stop}: the xdmf lists "
              f"{xdmf.count('<Time ')} times for {len(series(full))} snapshots")

    # The force-limited drive: recorded in the summary, and resumed in the middle of a
    # perturbation it gives the uninterrupted run's avalanches and perturbation records.
    limited = ["--set", 'protocol.perturb_drive="force_limited"', "--set", "protocol.perturb_max_force=50"]
    lfull = os.path.join(work, "limited_full")
    shutil.rmtree(lfull, ignore_errors=True)
    r = run(["run", tiny_silo, "--quiet"] + limited, lfull)
    ls = json.load(open(os.path.join(lfull, "summary.json"))) if r.returncode == 0 else {}
    check(r.returncode == 0 and ls.get("perturb_drive") == "force_limited" and
          ls.get("perturb_max_force") == 50, f"force_limited run ({r.returncode}): {r.stderr}")
    lpart = os.path.join(work, "limited_resumed")
    shutil.rmtree(lpart, ignore_errors=True)
    r = run(["run", tiny_silo, "--quiet", "--stop-after-steps", "45000"] + limited, lpart)
    m = checkpoint_meta(lpart) if r.returncode == 0 else {"protocol": {"state": -1}}
    check(m["protocol"]["state"] == 4, f"force_limited: the stop is not inside a perturbation: {m['protocol']}")
    r = resume(lpart)
    check(r.returncode == 0 and open(os.path.join(lpart, "avalanches.csv")).read() ==
          open(os.path.join(lfull, "avalanches.csv")).read(),
          f"force_limited resumed in a perturbation differs ({r.returncode}): {r.stderr}")

    # A finished run leaves nothing to resume; resume says so instead of running its tail again.
    check(not os.path.exists(os.path.join(full, "checkpoint.h5")), "a finished run left checkpoint.h5")
    r = subprocess.run([silodem, "resume", full, "--quiet"], capture_output=True, text=True, timeout=60)
    check(r.returncode == 2 and "nothing to resume" in r.stderr,
          f"resume of a finished run: {r.returncode} {r.stderr}")
    # A new run in a directory with an old run's checkpoint: the checkpoint goes at the start,
    # so after this run blows up (a step 2.8 times the Rayleigh time), resume has nothing to
    # continue, rather than the old run's state beside the new run's blowup.json.
    stale = os.path.join(work, "stale")
    shutil.rmtree(stale, ignore_errors=True)
    r = run(["run", tiny_silo, "--quiet", "--stop-after-steps", "2000"], stale)
    check(r.returncode == 0 and os.path.exists(os.path.join(stale, "checkpoint.h5")),
          f"stale: no checkpoint ({r.returncode}) {r.stderr}")
    # A plain run into it is refused (it would wipe a run meant for resume), files untouched;
    # with --overwrite it replaces it.
    r = run(["run", tiny_silo, "--quiet"], stale)
    check(r.returncode == 2 and "holds an earlier run (checkpoint.h5)" in r.stderr and
          f"silodem resume {stale}" in r.stderr and os.path.exists(os.path.join(stale, "checkpoint.h5")),
          f"run into a directory with a checkpoint: {r.returncode} {r.stderr}")
    r = run(["run", tiny_silo, "--quiet", "--overwrite", "--set", "run.timestep=3e-4", "--set",
             "run.force_timestep=true"], stale)
    check(r.returncode == 4 and os.path.exists(os.path.join(stale, "blowup.json")),
          f"stale: the forced step did not blow up ({r.returncode}) {r.stderr}")
    check(not os.path.exists(os.path.join(stale, "checkpoint.h5")), "stale: the old checkpoint is still there")
    r = subprocess.run([silodem, "resume", stale, "--quiet"], capture_output=True, text=True, timeout=60)
    check(r.returncode == 2 and "no checkpoint.h5" in r.stderr, f"stale: resume {r.returncode} {r.stderr}")

    # SIGINT in the middle of the discharge: a checkpoint, exit status 130, and a resume that
    # again gives the uninterrupted avalanche list.
    import signal
    sig = os.path.join(work, "sigint")
    shutil.rmtree(sig, ignore_errors=True)
    p = subprocess.Popen([silodem, "run", tiny_silo, "--progress", "json", "--out", sig],
                         stderr=subprocess.PIPE, text=True)
    for line in p.stderr:
        if line.startswith("{") and json.loads(line)["state"] in ("flow", "perturb", "relax"):
            p.send_signal(signal.SIGINT)
            break
    p.stderr.read()
    rc = p.wait(timeout=600)
    check(rc == 130, f"SIGINT: exit status {rc}, expected 130")
    check(os.path.exists(os.path.join(sig, "checkpoint.h5")), "SIGINT: no checkpoint")
    r = resume(sig)
    check(r.returncode == 0, f"resume after SIGINT failed: {r.stderr}")
    check(open(os.path.join(sig, "avalanches.csv")).read() == a, "resume after SIGINT differs")

    # A disk that fills up (a file-size limit stands in for it): the run fails with exit 1
    # and a message naming the file, never a crash; the avalanches so far are kept; a
    # checkpoint that does not fit leaves no half file and says so.
    def small_disk(limit):
        def apply():
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG, not death by signal
            resource.setrlimit(resource.RLIMIT_FSIZE,
                               (limit, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
        return apply
    # Limits from a run stopped at step 45 000: its particles.h5 fits, its checkpoint (larger)
    # does not, and the later snapshots of a full run do not either.
    ref = os.path.join(work, "full_disk_reference")
    shutil.rmtree(ref, ignore_errors=True)
    r = run(["run", tiny_silo, "--quiet", "--stop-after-steps", "45000"], ref)
    series = os.path.getsize(os.path.join(ref, "particles.h5"))
    ckpt = os.path.getsize(os.path.join(ref, "checkpoint.h5"))
    check(r.returncode == 0 and ckpt > series + 2000, f"reference for the full disk: {series} {ckpt}")
    # A resume without its snapshot series says that the series starts anew.
    os.remove(os.path.join(ref, "particles.h5"))
    r = resume(ref)
    check(r.returncode == 0 and "particles.h5 is missing" in r.stderr,
          f"resume without particles.h5 ({r.returncode}): {r.stderr}")
    # A series cut short (as a failed write leaves it) is kept aside and a new one starts.
    cutdir = os.path.join(work, "cut_series")
    shutil.rmtree(cutdir, ignore_errors=True)
    r = run(["run", tiny_silo, "--quiet", "--stop-after-steps", "45000"], cutdir)
    h5 = os.path.join(cutdir, "particles.h5")
    data = open(h5, "rb").read()
    open(h5, "wb").write(data[:len(data) // 2])
    r = resume(cutdir)
    check(r.returncode == 0 and "particles.h5.unreadable" in r.stderr and
          os.path.exists(h5 + ".unreadable") and
          open(os.path.join(cutdir, "avalanches.csv")).read() == a,
          f"resume with a cut series ({r.returncode}): {r.stderr}")
    # A run read from DIR/scene.toml itself, with --set: its resume leaves that file alone
    # (the user's input) and says how the checkpoint's scene differs.
    own = os.path.join(work, "own_scene")
    shutil.rmtree(own, ignore_errors=True)
    os.makedirs(own)
    shutil.copy(tiny_silo, os.path.join(own, "scene.toml"))
    mine = open(os.path.join(own, "scene.toml")).read()
    r = run(["run", os.path.join(own, "scene.toml"), "--quiet", "--stop-after-steps", "20000",
             "--set", "protocol.avalanches=3"], own)
    r = resume(own)
    check(r.returncode == 0 and "note:" in r.stderr and "protocol.avalanches" in r.stderr and
          "warning" not in r.stderr and open(os.path.join(own, "scene.toml")).read() == mine and
          not os.path.exists(os.path.join(own, "scene.toml.replaced")),
          f"resume of a run read from its own scene.toml ({r.returncode}): {r.stderr}")
    # A single run with --overwrite over an ensemble's directory replaces its record, so that
    # `resume` would continue this run, not the old ensemble.
    ens_dir = os.path.join(work, "overwritten_ensemble")
    shutil.rmtree(ens_dir, ignore_errors=True)
    r = run(["run", tiny_silo, "--quiet", "--replicas", "2", "--stop-after-steps", "20000"], ens_dir)
    check(r.returncode == 0 and os.path.exists(os.path.join(ens_dir, "ensemble.json")),
          f"stopped ensemble ({r.returncode}): {r.stderr}")
    r = run(["run", tiny_silo, "--quiet", "--overwrite", "--stop-after-steps", "20000"], ens_dir)
    check(r.returncode == 0 and not os.path.exists(os.path.join(ens_dir, "ensemble.json")) and
          os.path.exists(os.path.join(ens_dir, "checkpoint.h5")),
          f"single run over an ensemble's directory: {r.stderr} {os.listdir(ens_dir)}")
    # The ensemble's own progress.json cannot be written (a directory in the way of its
    # temporary): a report, not a result: said once, and the ensemble runs to its end.
    blocked = os.path.join(work, "ensemble_progress_blocked")
    shutil.rmtree(blocked, ignore_errors=True)
    os.makedirs(os.path.join(blocked, "progress.json.tmp", "in_the_way"))
    r = run(["run", tiny_silo, "--quiet", "--replicas", "2"], blocked)
    check(r.returncode == 0 and r.stderr.count("progress.json") == 1 and
          all(os.path.exists(os.path.join(blocked, f"replica_00{k}", "summary.json")) for k in (0, 1)),
          f"ensemble whose progress cannot be written ({r.returncode}): {r.stderr}")
    for what, args, limit in (("snapshot", [], series + 1000),
                              ("checkpoint", ["--stop-after-steps", "45000"], (series + ckpt) // 2),
                              ("ensemble", ["--replicas", "2"], series + 1000)):
        out = os.path.join(work, f"full_disk_{what}")
        shutil.rmtree(out, ignore_errors=True)
        r = subprocess.run([silodem, "run", tiny_silo, "--quiet", "--out", out] + args,
                           capture_output=True, text=True, timeout=600, preexec_fn=small_disk(limit))
        check(r.returncode == 1 and "failed" in r.stderr and "HDF5-DIAG" not in r.stderr,
              f"full disk at the {what}: exit {r.returncode}, {r.stderr[-600:]}")
        check(not any(f.endswith(".tmp") for _, _, fs_ in os.walk(out) for f in fs_),
              f"full disk at the {what}: a temporary file was left: {list(os.walk(out))}")
        if what == "snapshot":
            so_far = (open(os.path.join(out, "avalanches.csv")).read().splitlines()
                      if os.path.exists(os.path.join(out, "avalanches.csv")) else [])
            check("particles.h5" in r.stderr and len(so_far) >= 1 and
                  so_far == a.splitlines()[:len(so_far)] and
                  not os.path.exists(os.path.join(out, "summary.json")),
                  f"full disk at a snapshot: {r.stderr[-400:]} {os.listdir(out)} {so_far}")
        if what == "checkpoint":
            check("there is no earlier checkpoint" in r.stderr and
                  not os.path.exists(os.path.join(out, "checkpoint.h5")),
                  f"full disk at the checkpoint: {r.stderr[-400:]} {os.listdir(out)}")

    # Silo input errors, before anything runs.
    for args, must in [(["--set", "scene.orifice_diameter=0.2"], "scene.orifice_diameter"),
                       (["--set", "scene.grain_count=100000"], "random close packing"),
                       (["--set", "scene.gravity=0"], "scene.gravity"),
                       (["--set", "protocol.avalanches=0"], "protocol.avalanches"),
                       (["--set", "protocol.avalanches=1e300"], "[1, 1e9]"),
                       (["--set", "protocol.fill_batch=inf"], "protocol.fill_batch"),
                       (["--set", "protocol.fill_velocity=inf"], "protocol.fill_velocity"),
                       (["--set", "protocol.max_avalanche_time=1e300"], "at most 1e15 steps"),
                       (["--set", "protocol.perturb_width=0.01"], "contain the orifice"),
                       (["--set", "protocol.perturb_drive=piston"],
                        'protocol.perturb_drive = "piston": allowed values are kinematic, force_limited'),
                       (["--set", "protocol.perturb_max_force=0"],
                        "protocol.perturb_max_force = 0: must be > 0 (grain weights"),
                       (["--set", "protocol.perturb_max_force=nan"],
                        "protocol.perturb_max_force = nan: must be > 0"),
                       (["--set", "protocol.perturb_max_force=inf"],
                        "protocol.perturb_max_force = inf: must be > 0")]:
        out = os.path.join(work, "bad_silo")
        shutil.rmtree(out, ignore_errors=True)
        r = run(["run", tiny_silo, "--quiet"] + args, out)
        check(r.returncode == 2 and must in r.stderr, f"{args}: {r.returncode} {r.stderr}")
        check(not os.path.exists(out), f"{args}: created the output directory")


def blowup():
    import h5py

    out = os.path.join(work, "blowup")
    shutil.rmtree(out, ignore_errors=True)
    # 1.9 Rayleigh times: the hopper's grains are driven into each other within 100 steps.
    r = run(["run", example, "--set", "run.timestep=2e-4", "--set", "run.force_timestep=true",
             "--set", "run.duration=0.5"], out)
    check(r.returncode == 4, f"blow-up exited {r.returncode}, not 4: {r.stderr}")
    for words in ["numerical blow-up at step", "smaller [run] timestep", "blowup.h5"]:
        check(words in r.stderr, f"blow-up message lacks '{words}': {r.stderr}")
    check(not os.path.exists(os.path.join(out, "summary.json")), "a blown-up run wrote summary.json")
    info = json.load(open(os.path.join(out, "blowup.json")))
    check(info["cause"] in ("non_finite", "overlap", "energy_jump"), f"cause {info['cause']}")
    check(len(info["grain_ids"]) >= 1, "no grain ids in blowup.json")
    check(f"step {info['step']}" in r.stderr, "blowup.json step differs from the message")
    with h5py.File(os.path.join(out, "blowup.h5"), "r") as f:
        g = f["snapshots/0"]
        check(g["position"].shape == (300, 3), "blowup.h5 positions")
        check(g.attrs["step"] == info["step"], "blowup.h5 is not the state of the blow-up step")
        check("contacts" in g, "blowup.h5 has no contacts")
        ids = set(g["id"][:].tolist())
        check(all(i in ids for i in info["grain_ids"]), "named grains missing from blowup.h5")
    check(os.path.exists(os.path.join(out, "blowup.xdmf")), "no blowup.xdmf")


def accuracy():
    import csv

    out = os.path.join(work, "accuracy")
    shutil.rmtree(out, ignore_errors=True)
    r = run(["accuracy", "--quick", "--quiet"], out)
    check(r.returncode == 0, f"accuracy exited {r.returncode}: {r.stderr}")
    rows = list(csv.DictReader(open(os.path.join(out, "accuracy.csv"))))
    cases = {"restitution_grain_grain", "restitution_grain_wall", "contact_time_grain_grain",
             "rolling_5_7", "rim_rest", "packing_fraction", "floor_load", "discharge_rate"}
    steps = {0.05, 0.1, 0.2, 0.35}
    got = {(x["case"], float(x["dt_over_rayleigh"])) for x in rows}
    want = {(c, s) for c in cases for s in steps} | {("mean_avalanche", 0.1), ("mean_avalanche", 0.2)}
    check(got == want, f"accuracy.csv rows: {sorted(got)}")
    info = run(["info"]).stdout
    precision = next(l.split(":")[1].strip() for l in info.splitlines() if l.startswith("precision:"))
    for x in rows:
        check(x["precision"] == precision and float(x["wall_seconds"]) > 0, f"row {x}")
    # The rebuild-policy axis: fixed intervals beside the displacement trigger, at 0.1 t_R.
    policy = {(x["case"], int(x["rebuild_every"])) for x in rows if float(x["dt_over_rayleigh"]) == 0.1}
    check(policy >= {(c, n) for c in ("packing_fraction", "floor_load", "discharge_rate")
                     for n in (0, 20, 200)}, f"rebuild-policy rows: {sorted(policy)}")
    fine = {x["case"]: x for x in rows if float(x["dt_over_rayleigh"]) == 0.05}
    # Theory at the finest step: restitution and the 5/7 rolling speed within 1 %, the resting
    # height on the slot rim within 5 % of the Hertz overlap.
    for c in ("restitution_grain_grain", "restitution_grain_wall", "rolling_5_7"):
        check(float(fine[c]["error"]) < 0.01, f"{c} error {fine[c]['error']}")
    check(float(fine["rim_rest"]["error"]) < 0.05, f"rim_rest error {fine['rim_rest']['error']}")
    check(abs(float(fine["rolling_5_7"]["value"]) - 5 / 7) < 0.01, "rolling speed")
    phi = float(fine["packing_fraction"]["value"])
    check(0.45 < phi < 0.66, f"packing fraction {phi} is not that of a random packing")
    # Discharge through the 8 d slot against Beverloo in 2D, W = C n sqrt(g) (D - k d)^(3/2),
    # with n the number of discs per area at a packing fraction of 0.82, k = 1.5: experiments
    # and simulations of quasi-2D silos give C between 0.5 and 1.2.
    d, D, g = 0.01, 0.08, 9.81
    n = 0.82 / (math.pi / 4 * d * d)
    c = float(fine["discharge_rate"]["value"]) / (n * math.sqrt(g) * (D - 1.5 * d) ** 1.5)
    check(0.5 < c < 1.2, f"Beverloo coefficient {c} of the discharge rate")
    s_ref = next(x for x in rows if x["case"] == "mean_avalanche" and float(x["dt_over_rayleigh"]) == 0.1)
    check(float(s_ref["value"]) >= 1, f"<s> = {s_ref['value']}: the silo never flowed")
    rec = json.load(open(os.path.join(out, "recommended.json")))
    for k in ("dt_over_rayleigh", "precision", "skin", "rebuild_every", "dt_limit_over_rayleigh"):
        check(k in rec, f"recommended.json lacks {k}")
    check(rec["dt_over_rayleigh"] in steps, "recommended step is not on the grid")
    check(rec["rebuild_every"] == 0, "the recommendation must rebuild on displacement")
    check(rec["dt_limit_over_rayleigh"] >= rec["dt_over_rayleigh"], "recommended above the limit")
    check(os.path.getsize(os.path.join(out, "accuracy.png")) > 10000, "no accuracy.png")


def analysis():
    import csv

    # `fit` on points drawn exactly from the law recovers A and B; `convert-jn` as in SPEC 5.
    os.makedirs(work, exist_ok=True)
    pts = os.path.join(work, "points.csv")
    A, B = 0.4, 30.0
    with open(pts, "w") as f:
        f.write("pi2,pi3,mean_avalanche,stderr_avalanche\n")
        for pi2 in (1.5, 2.0, 3.0, 4.0):
            for pi3 in (1e-5, 1e-4, 5e-4):
                s = math.exp(A * (pi2 - 1) ** 2 + B * math.sqrt(pi3)) - 1
                f.write(f"{pi2},{pi3},{s!r},{0.05 * (s + 1)!r}\n")
    r = run(["fit", pts, "--dim", "2", "--json"])
    check(r.returncode == 0, f"fit failed: {r.stderr}")
    j = json.loads(r.stdout)
    for k in ("A", "A_err", "B", "B_err", "cov_AB", "alpha", "chi2_per_dof", "n_points"):
        check(k in j, f"fit --json lacks {k}")
    # cov(A, B) from the weighted normal equations, computed here independently.
    rows_fit = [l.split(",") for l in open(pts).read().splitlines()[1:]]
    S = [[0.0, 0.0], [0.0, 0.0]]
    for p2, p3, m, e in ((float(a), float(b), float(c), float(d)) for a, b, c, d in rows_fit):
        w = ((m + 1) / e) ** 2
        x = ((p2 - 1) ** 2, math.sqrt(p3))
        for i_ in (0, 1):
            for k_ in (0, 1):
                S[i_][k_] += w * x[i_] * x[k_]
    det = S[0][0] * S[1][1] - S[0][1] ** 2
    check(abs(j["cov_AB"] - (-S[0][1] / det)) < 1e-9 * abs(S[0][1] / det) and
          abs(j["A_err"] - math.sqrt(S[1][1] / det)) < 1e-9 * j["A_err"], f"cov_AB: {j}")
    check(abs(j["A"] - A) < 1e-9 and abs(j["B"] - B) < 1e-6, f"fit gave {j}")
    check(j["alpha"] == 2 and j["n_points"] == 12, f"fit gave {j}")
    r = run(["fit", pts, "--dim", "4"])
    check(r.returncode == 2 and "--dim 4" in r.stderr, f"bad --dim: {r.stderr}")
    r = run(["convert-jn", "--J", "0.75", "--N", "2", "--J-err", "0.01", "--json"])
    check(r.returncode == 0, f"convert-jn failed: {r.stderr}")
    j = json.loads(r.stdout)
    # q = 1/2, <s> = 1; d<s>/dJ = q / (N (1-J) (1-q)^2) = 4 in magnitude.
    check(abs(j["mean_avalanche"] - 1) < 1e-12 and abs(j["mean_avalanche_err"] - 0.04) < 1e-12,
          f"convert-jn gave {j}")
    r = run(["convert-jn", "--J", "0", "--N", "100"])
    check(r.returncode == 2 and "infinite" in r.stderr, f"J = 0: {r.stderr}")
    jn = os.path.join(work, "jn.csv")
    with open(jn, "w") as f:
        f.write("J,N\n0.5,1\n0.75,2\n")
    r = run(["convert-jn", "--csv", jn])
    check(r.returncode == 0, f"convert-jn --csv failed: {r.stderr}")
    out = list(csv.DictReader(r.stdout.splitlines()))
    check([float(x["mean_avalanche"]) for x in out] == [1.0, 1.0], f"convert-jn --csv: {out}")
    check(all(math.isnan(float(x["mean_avalanche_err"])) for x in out),
          f"convert-jn --csv without J_err: an error that is not unknown: {out}")
    r = run(["convert-jn", "--J", "0.75", "--N", "2", "--json"])
    check(r.returncode == 0 and json.loads(r.stdout)["mean_avalanche_err"] is None,
          f"convert-jn without --J-err: {r.stdout} {r.stderr}")
    # A value typed is checked and named; a missing one is asked for; a blank J_err is unknown.
    r = run(["convert-jn", "--J", "-0.2", "--N", "5"])
    check(r.returncode == 2 and "J = -0.2" in r.stderr, f"--J -0.2: {r.returncode} {r.stderr}")
    r = run(["convert-jn", "--J", "0.5"])
    check(r.returncode == 2 and "needs --J and --N" in r.stderr, f"no --N: {r.returncode} {r.stderr}")
    with open(jn, "w") as f:
        f.write("J,N,J_err\n0.75,2,0.01\n0.75,2,\n")
    r = run(["convert-jn", "--csv", jn])
    out = list(csv.DictReader(r.stdout.splitlines()))
    check(r.returncode == 0 and abs(float(out[0]["mean_avalanche_err"]) - 0.04) < 1e-12 and
          math.isnan(float(out[1]["mean_avalanche_err"])), f"convert-jn blank J_err: {r.stdout} {r.stderr}")
    # A J_err that is not a number stops with its cell named, and no table is printed half.
    with open(jn, "w") as f:
        f.write("J,N,J_err\n0.75,2,0.01\n0.75,2,abc\n")
    r = run(["convert-jn", "--csv", jn])
    check(r.returncode == 2 and "jn.csv:3: column 'J_err' = 'abc'" in r.stderr and r.stdout == "",
          f"convert-jn bad J_err: {r.returncode} {r.stdout} {r.stderr}")
    # A sweep's table: a row without a counted avalanche is left out, and said so.
    swept = os.path.join(work, "points_swept.csv")
    lines = open(pts).read().splitlines()
    with open(swept, "w") as f:
        f.write(lines[0] + ",complete\n" + "".join(l + ",1\n" for l in lines[1:]) + "5.0,1e-4,nan,nan,0\n")
    r = run(["fit", swept, "--dim", "2", "--json"])
    j = json.loads(r.stdout) if r.returncode == 0 else {}
    why = ":14 (complete = 0, no counted avalanche: mean_avalanche = nan cannot enter the fit)"
    check(r.returncode == 0 and j["n_points"] == 12 and j["points_left_out"] == [swept + why] and
          "1 point left out: " + swept + why in r.stderr and j["points_incomplete"] == [],
          f"fit of a sweep table with an unfinished row: {r.returncode} {r.stdout[-200:]} {r.stderr}")
    # A row short of its target but with avalanches (complete = 0) is fitted, with a warning
    # that names it and what it lacks: here on the law, so A and B stay as they were.
    short = os.path.join(work, "points_short.csv")
    s5 = math.exp(A * 4 ** 2 + B * math.sqrt(1e-4)) - 1
    with open(short, "w") as f:
        f.write(lines[0] + ",complete,n_avalanches,avalanches_target,replicas_failed\n" +
                "".join(l + ",1,200,200,0\n" for l in lines[1:]) +
                f"5.0,1e-4,{s5!r},{0.05 * (s5 + 1)!r},0,120,200,1\n")
    r = run(["fit", short, "--dim", "2", "--json"])
    js = json.loads(r.stdout) if r.returncode == 0 else {}
    named = short + ":14 (complete = 0: 120 of 200 counted avalanches, 1 replica failed)"
    check(r.returncode == 0 and js["n_points"] == 13 and js["points_incomplete"] == [named] and
          "warning: 1 point short of its target" in r.stderr and named in r.stderr and
          abs(js["A"] - A) < 1e-9 and abs(js["B"] - B) < 1e-6,
          f"fit of a sweep table with a short row: {r.returncode} {r.stdout[-300:]} {r.stderr}")
    # The errors scaled by sqrt(chi2/dof), against a fit done here: noisy points (sigma of
    # ln(<s>+1) 0.05, drawn with a fixed seed), the 2x2 weighted normal equations solved by
    # hand, chi2 from their residuals; to 1e-7 (the program solves by QR).
    import random
    rnd = random.Random(33)
    noisy = os.path.join(work, "points_noisy.csv")
    rows_n = []
    for pi2 in (1.5, 2.0, 3.0, 4.0):
        for pi3 in (1e-5, 1e-4, 5e-4):
            y = A * (pi2 - 1) ** 2 + B * math.sqrt(pi3) + rnd.gauss(0, 0.05)
            rows_n.append((pi2, pi3, math.expm1(y), 0.05 * math.exp(y)))
    with open(noisy, "w") as f:
        f.write("pi2,pi3,mean_avalanche,stderr_avalanche\n")
        f.write("".join(f"{a!r},{b!r},{c!r},{d!r}\n" for a, b, c, d in rows_n))
    S00 = S01 = S11 = T0 = T1 = 0.0
    for p2, p3, m, e in rows_n:
        w = ((m + 1) / e) ** 2
        x0, x1, yv = (p2 - 1) ** 2, math.sqrt(p3), math.log1p(m)
        S00, S01, S11 = S00 + w * x0 * x0, S01 + w * x0 * x1, S11 + w * x1 * x1
        T0, T1 = T0 + w * x0 * yv, T1 + w * x1 * yv
    det = S00 * S11 - S01 ** 2
    An, Bn = (S11 * T0 - S01 * T1) / det, (S00 * T1 - S01 * T0) / det
    chi2 = sum(((math.log1p(m) - An * (p2 - 1) ** 2 - Bn * math.sqrt(p3)) * (m + 1) / e) ** 2
               for p2, p3, m, e in rows_n)
    scale = math.sqrt(chi2 / (len(rows_n) - 2))
    r = run(["fit", noisy, "--dim", "2", "--json"])
    jn_ = json.loads(r.stdout) if r.returncode == 0 else {}
    for key, want in (("A_err_scaled", math.sqrt(S11 / det) * scale),
                      ("B_err_scaled", math.sqrt(S00 / det) * scale)):
        check(key in jn_ and abs(jn_[key] - want) < 1e-7 * want, f"fit --json {key}: {jn_.get(key)} vs {want}")
    check(all(k in jn_ for k in ("A_err", "B_err", "chi2_per_dof")), f"fit --json lost a key: {jn_}")
    r = run(["fit", noisy, "--dim", "2"])
    check(r.returncode == 0 and "scaled by sqrt(chi2/dof)" in r.stdout and
          f"+- {math.sqrt(S11 / det) * scale:.2g} scaled" in r.stdout,
          f"fit's text has no scaled errors: {r.stdout}")
    r = run(["fit", noisy, "--dim", "2", "--free-alpha", "--json"])
    jf = json.loads(r.stdout) if r.returncode == 0 else {}
    for key in ("A", "B", "alpha"):
        check(f"{key}_err_scaled" in jf and
              abs(jf[f"{key}_err_scaled"] - jf[f"{key}_err"] * math.sqrt(jf["chi2_per_dof"])) <
              1e-12 * jf[f"{key}_err_scaled"], f"fit --free-alpha --json {key}_err_scaled: {jf}")
    # Points with no error to weigh them by (one avalanche: nan; sizes all equal: 0) are left
    # out by name, and the others fitted as without them; a stderr that is not a number stops.
    with open(swept, "a") as f:
        f.write("5.0,1e-4,3,nan,1\n5.0,1e-4,0,0,1\n")
    r = run(["fit", swept, "--dim", "2", "--json"])
    j2 = json.loads(r.stdout) if r.returncode == 0 else {}
    check(r.returncode == 0 and j2["n_points"] == 12 and j2["A"] == j["A"] and
          j2["points_left_out"][1:] == [swept + ":15 (stderr_avalanche = nan: unknown, fewer than two avalanches)",
                                        swept + ":16 (stderr_avalanche = 0: no scatter among its sizes)"],
          f"fit with unweighable points: {r.returncode} {r.stdout[-300:]} {r.stderr}")
    with open(swept, "a") as f:
        f.write("5.0,1e-4,3,abc,1\n")
    r = run(["fit", swept, "--dim", "2"])
    check(r.returncode == 2 and ":17: column 'stderr_avalanche' = 'abc'" in r.stderr,
          f"fit with a stderr that is not a number: {r.returncode} {r.stderr}")
    literature_marks(pts)


def literature_marks(pts):
    """`silodem plot` of a points table: the scaling law marks every material of
    silo/data/literature_materials.csv that has a pi3, at that pi3 (the script's sidecar
    plots/scaling_law_materials.json lists the marks; no pixels are read). Then the script
    itself: --materials takes another table, and a missing table gives the figure without
    marks and one line that says so, not an error."""
    import csv

    plotted = os.path.join(work, "plot_marks")
    shutil.rmtree(plotted, ignore_errors=True)
    os.makedirs(plotted)
    shutil.copy(pts, os.path.join(plotted, "points.csv"))
    sidecar = os.path.join(plotted, "plots", "scaling_law_materials.json")
    figure = os.path.join(plotted, "plots", "scaling_law.png")
    r = run(["plot", plotted])
    check(r.returncode == 0 and os.path.exists(os.path.join(plotted, "fit.json")) and
          os.path.getsize(figure) > 5000, f"plot with literature marks: {r.returncode} {r.stderr}")
    table = os.path.join(source, "silo", "data", "literature_materials.csv")
    want = sorted((x["material"], f"{x['reference']} {x['year']}", float(x["pi3"]))
                  for x in csv.DictReader(open(table, newline="")) if x["pi3"] != "")
    j = json.load(open(sidecar)) if os.path.exists(sidecar) else {}
    got = sorted((m["material"], m["study"], m["pi3"]) for m in j.get("marks", []))
    # The script reads the table shipped beside it (share/silodem/data), a copy of the source's.
    shipped = [l.split(":", 1)[1].strip() for l in run(["info"]).stdout.splitlines()
               if l.startswith("shipped files:")]
    beside = os.path.join(shipped[0] if shipped else "?", "data", "literature_materials.csv")
    check(j.get("table_found") is True and os.path.realpath(j["table"]) == os.path.realpath(beside)
          and open(beside).read() == open(table).read(),
          f"the plot's literature table: {j.get('table')} (want {beside}, a copy of {table})")
    check(len(want) > 20 and got == want, f"literature marks: {len(got)} drawn, {len(want)} in the table")
    check(any(m["pi3"] == 0 for m in j.get("marks", [])), "the rigid grains (pi3 = 0) unmarked")
    check("literature table" not in r.stderr, f"plot says the table is missing: {r.stderr}")
    script = os.path.join(source, "silo", "plots", "plot_sweep.py")
    small = os.path.join(work, "two_materials.csv")
    with open(table, newline="") as f:
        lines = f.read().splitlines()
    with open(small, "w") as f:
        f.write("\n".join(lines[:1] + lines[-2:]) + "\n")
    r = subprocess.run([sys.executable, script, plotted, "--materials", small], capture_output=True,
                       text=True, timeout=600)
    j = json.load(open(sidecar))
    check(r.returncode == 0 and len(j["marks"]) == 2 and j["table"] == small,
          f"plot --materials {small}: {r.returncode} {len(j['marks'])} marks {r.stderr}")
    os.remove(figure)
    missing = os.path.join(work, "no_such_table.csv")
    r = subprocess.run([sys.executable, script, plotted, "--materials", missing], capture_output=True,
                       text=True, timeout=600)
    said = [l for l in r.stderr.splitlines() if "literature table" in l]
    j = json.load(open(sidecar))
    check(r.returncode == 0 and os.path.getsize(figure) > 5000 and j["table_found"] is False and
          j["marks"] == [] and len(said) == 1 and missing in said[0],
          f"plot without the literature table: {r.returncode} {j} {r.stderr}")


def tiny_sweep(name, body):
    """WORK/NAME.toml: a sweep of the tiny silo, BODY after its [sweep] base line; the output
    directory WORK/NAME is emptied. Returns (spec, out)."""
    spec = os.path.join(work, name + ".toml")
    with open(spec, "w") as f:
        f.write(f'[sweep]\nbase = "{tiny_silo}"\n' + body)
    out = os.path.join(work, name)
    shutil.rmtree(out, ignore_errors=True)
    return spec, out


def sweep():
    """Two points of the tiny silo (gravity axis, one replica each): points.csv and sweep.h5
    hold what the runs' summaries say; a sweep killed with SIGKILL mid-run (driver and runs
    alike) and rerun gives exactly the avalanche lists of an uninterrupted sweep, without
    rerunning what had finished."""
    import csv
    import signal
    import time

    import h5py

    os.makedirs(work, exist_ok=True)
    spec, full = tiny_sweep("sweep_full", 'replicas = 1\n[sweep.set]\n"protocol.avalanches" = 3\n'
                            '[[axis]]\nkey = "scene.gravity"\nvalues = [98.1, 150]\n')
    r = run(["sweep", spec, "--quiet"], full)
    check(r.returncode == 0, f"sweep failed ({r.returncode}): {r.stderr}")
    rows = list(csv.DictReader(open(os.path.join(full, "points.csv"))))
    check(len(rows) == 2, f"{len(rows)} rows in points.csv")
    for k, g in enumerate((98.1, 150.0)):
        x = rows[k]
        check(float(x["scene.gravity"]) == g, f"row {k}: gravity {x['scene.gravity']}")
        s = json.load(open(os.path.join(full, "points", f"p{k:04d}", "r0", "summary.json")))
        check(x["complete"] == "1" and int(float(x["n_avalanches"])) == 3, f"row {k}: {x}")
        check(abs(float(x["pi3"]) - 1500 * g * 0.01 / 1e8) < 1e-15, f"row {k}: pi3 {x['pi3']}")
        check(abs(float(x["mean_avalanche"]) - s["mean_avalanche"]) < 1e-9 and
              abs(float(x["stderr_avalanche"]) - s["stderr_avalanche"]) < 1e-9, f"row {k} vs summary")
        check(s["seed"] == 7 + 1000 * k, f"point {k} ran with seed {s['seed']}")
        # The settle threshold over N m g d: 200 spheres of 1500 kg/m^3, d = 1 cm, at this g.
        weight = 200 * 1500 * math.pi / 6 * 0.01 ** 3 * g * 0.01
        check(s["settle_kinetic_energy"] == 1e-6 and
              abs(s["settle_kinetic_energy_per_weight"] - 1e-6 / weight) < 1e-12 * 1e-6 / weight,
              f"point {k}: settle threshold per weight {s.get('settle_kinetic_energy_per_weight')}")
        check(x["replicas_unsettled"] == "0", f"row {k}: replicas_unsettled {x['replicas_unsettled']}")
    with h5py.File(os.path.join(full, "sweep.h5"), "r") as f:
        check(list(f["points/scene.gravity"][:]) == [98.1, 150.0], "sweep.h5 gravity column")
        check(abs(f["points/mean_avalanche"][1] - float(rows[1]["mean_avalanche"])) < 1e-9, "sweep.h5 <s>")
    r = run(["fit", os.path.join(full, "points.csv")])
    check(r.returncode == 2 and "at least 3 points" in r.stderr, f"fit of 2 points: {r.stderr}")
    # The table says its geometry: a --dim of the other one is refused.
    check(all(x["dim"] == "2" for x in rows), f"dim column: {[x['dim'] for x in rows]}")
    r = run(["fit", os.path.join(full, "points.csv"), "--dim", "3"])
    check(r.returncode == 2 and "a table of quasi-2D silos (column dim = 2)" in r.stderr,
          f"fit --dim 3 of a quasi-2D table: {r.stderr}")
    # The figures (two points: no fit to draw, said so; the tiny silo keeps clog snapshots).
    r = run(["plot", full])
    check(r.returncode == 0 and "no fit drawn" in r.stderr, f"plot: {r.returncode} {r.stderr}")
    for name in ("scaling_law", "ccdf", "histogram", "discharge", "arch"):
        for ext in ("png", "pdf"):
            path = os.path.join(full, "plots", f"{name}.{ext}")
            check(os.path.exists(path) and os.path.getsize(path) > 5000, f"no {path}")
    # One run's directory: its distribution and arch. A directory name with a quote in it is
    # only a name (the script runs without a shell).
    quoted = os.path.join(work, "it's a run")
    shutil.rmtree(quoted, ignore_errors=True)
    shutil.copytree(os.path.join(full, "points", "p0001", "r0"), quoted)
    r = run(["plot", quoted])
    check(r.returncode == 0, f"plot of one run: {r.returncode} {r.stderr}")
    for name in ("ccdf", "histogram", "arch"):
        path = os.path.join(quoted, "plots", f"{name}.png")
        check(os.path.exists(path) and os.path.getsize(path) > 5000, f"no {path}")
    check(not os.path.exists(os.path.join(quoted, "plots", "scaling_law.png")), "one run: a scaling law")
    nothing = os.path.join(work, "not_a_run")
    os.makedirs(nothing, exist_ok=True)
    r = run(["plot", nothing])
    check(r.returncode == 2 and "neither a sweep directory" in r.stderr, f"plot of {nothing}: {r.stderr}")
    # A points table written by hand (the columns fit reads): the scaling law with its fit.
    hand = os.path.join(work, "hand_table")
    os.makedirs(hand, exist_ok=True)
    with open(os.path.join(hand, "points.csv"), "w") as f:
        f.write("pi2,pi3,mean_avalanche,stderr_avalanche\n2,1e-5,10,1\n3,1e-5,50,4\n4,1e-4,200,20\n"
                "3,1e-4,40,3\n")
    r = run(["plot", hand])
    check(r.returncode == 0 and os.path.exists(os.path.join(hand, "fit.json")) and
          os.path.exists(os.path.join(hand, "plots", "scaling_law.png")), f"plot of a hand table: {r.stderr}")
    # protocol.settle_timeout = "open": the point whose settle reached its cap runs on, and
    # points.csv counts its replica as unsettled.
    # A run that stops early (a flow that does not clog within max_avalanche_time) makes the
    # sweep's status 3, and so does a rerun that finds it done, naming it.
    spec_s, short = tiny_sweep("sweep_short", '[sweep.set]\n"protocol.max_avalanche_time" = 0.01\n'
                               '[[axis]]\nkey = "scene.gravity"\nvalues = [98.1]\n')
    r = run(["sweep", spec_s], short)
    check(r.returncode == 3 and "stopped early" in r.stderr and "<s> = - (0 avalanches)" in r.stderr,
          f"sweep with a run stopped early: {r.returncode} {r.stderr}")
    r = run(["sweep", spec_s], short)
    check(r.returncode == 3 and "stopped early in an earlier session: flow: no clog" in r.stderr,
          f"rerun of a sweep with a run stopped early: {r.returncode} {r.stderr}")
    # Its axis moves two keys together, one of them not a number (count_first at its default):
    # a column each in points.csv, and in sweep.h5 the text as written, not NaN.
    spec_u, unsettled = tiny_sweep("sweep_unsettled",
                                   'replicas = 1\n[sweep.set]\n"protocol.avalanches" = 1\n'
                                   '"protocol.settle_timeout" = "open"\n[[axis]]\n'
                                   'keys = ["protocol.settle_max_time", "protocol.count_first"]\n'
                                   'values = [[20, false], [0.02, false]]\n')
    r = run(["sweep", spec_u, "--quiet"], unsettled)
    check(r.returncode == 0, f"sweep with settle_timeout = open failed ({r.returncode}): {r.stderr}")
    rows_u = list(csv.DictReader(open(os.path.join(unsettled, "points.csv"))))
    check([(x["replicas_unsettled"], x["complete"]) for x in rows_u] == [("0", "1"), ("1", "1")],
          f"replicas_unsettled: {[(x['replicas_unsettled'], x['complete']) for x in rows_u]}")
    # One avalanche has no standard error: unknown (null), not 0.
    s = json.load(open(os.path.join(unsettled, "points", "p0000", "r0", "summary.json")))
    check(s["n_avalanches"] == 1 and s["stderr_avalanche"] is None and s["std_avalanche"] is None,
          f"one avalanche's error: {s['n_avalanches']} {s['stderr_avalanche']} {s['std_avalanche']}")
    check(rows_u[0]["stderr_avalanche"] == "nan", f"points.csv error of one avalanche: {rows_u[0]}")
    check([(x["protocol.settle_max_time"], x["protocol.count_first"], x["dim"]) for x in rows_u] ==
          [("20", "false", "2"), ("0.02", "false", "2")], f"points.csv axis columns: {rows_u}")
    with h5py.File(os.path.join(unsettled, "sweep.h5"), "r") as f:
        check([v.decode() if isinstance(v, bytes) else v for v in f["points/protocol.count_first"][:]]
              == ["false", "false"] and list(f["points/protocol.settle_max_time"][:]) == [20, 0.02],
              "sweep.h5 axis columns")

    # Spread over two MPI ranks (one point each): the same avalanches as the serial sweep.
    spread = os.path.join(work, "sweep_mpi")
    shutil.rmtree(spread, ignore_errors=True)
    mpirun = shutil.which("mpirun")
    check(mpirun is not None, "no mpirun (Debian: openmpi-bin)")
    if mpirun:
        r = subprocess.run([mpirun, "--allow-run-as-root", "--oversubscribe", "-n", "2", silodem,
                            "sweep", spec, "--out", spread, "--threads", "1"],
                           capture_output=True, text=True, timeout=600)
        check(r.returncode == 0, f"mpirun sweep failed ({r.returncode}): {r.stderr}")
        check("rank 0/2" in r.stderr and "rank 1/2" in r.stderr and "1 of them here" in r.stderr,
              f"not spread over two ranks: {r.stderr}")
        check(list(csv.DictReader(open(os.path.join(spread, "points.csv"))))[1]["complete"] == "1",
              "mpi points.csv incomplete")
        for k in (0, 1):
            a = open(os.path.join(full, "points", f"p{k:04d}", "r0", "avalanches.csv")).read()
            b = open(os.path.join(spread, "points", f"p{k:04d}", "r0", "avalanches.csv")).read()
            check(a == b, f"point {k}: avalanches differ between the serial and the MPI sweep")
    # Both points as one ensemble (one child, one set of arrays): the same avalanches.
    grouped = os.path.join(work, "sweep_ensemble")
    shutil.rmtree(grouped, ignore_errors=True)
    r = run(["sweep", spec, "--ensemble", "2", "--progress-every", "1"], grouped)
    check(r.returncode == 0, f"ensemble sweep failed ({r.returncode}): {r.stderr}")
    check("ensemble of 2 runs (points 0-1)" in r.stderr and "avalanches" in r.stderr,
          f"no progress line on the running ensemble: {r.stderr}")
    prog = json.load(open(os.path.join(grouped, "points", "p0000", "r0", "progress.json")))
    check(prog["replicas_done"] == 2 and prog["avalanches"] == prog["avalanches_target"] == 6,
          f"progress.json at the end: {prog}")
    check(prog.get("states") == {"done": 2}, f"progress.json's member states at the end: {prog}")
    check("members: " in r.stderr, f"no member states in the ensemble's progress line: {r.stderr}")
    check(os.path.exists(os.path.join(grouped, "points", "p0000", "r0", "ensemble.json")),
          "the points did not run as an ensemble")
    for k in (0, 1):
        a = open(os.path.join(full, "points", f"p{k:04d}", "r0", "avalanches.csv")).read()
        b = open(os.path.join(grouped, "points", f"p{k:04d}", "r0", "avalanches.csv")).read()
        check(a == b, f"point {k}: avalanches differ between the serial and the ensemble sweep")
    rows = list(csv.DictReader(open(os.path.join(grouped, "points.csv"))))
    check(len(rows) == 2 and all(row["complete"] == "1" for row in rows), "ensemble points.csv")
    # A point that blows up (forced to 1.9 Rayleigh times) in the same ensemble as a healthy
    # one: the healthy one ends with the serial sweep's avalanches, the other is reported, kept
    # out of the statistics, and not rerun by a rerun of the sweep.
    bspec, bdir = tiny_sweep("sweep_blowup", 'replicas = 1\n[sweep.set]\n"protocol.avalanches" = 3\n'
                             '"run.force_timestep" = true\n'
                             '[[axis]]\nkey = "run.timestep"\nvalues = [1e-5, 2e-4]\n')
    r = run(["sweep", bspec, "--ensemble", "2"], bdir)
    check(r.returncode == 1 and "point 1 replica 0 (run.timestep=0.0002): blew up" in r.stderr,
          f"sweep with a blow-up: exit {r.returncode}: {r.stderr}")
    a = open(os.path.join(full, "points", "p0000", "r0", "avalanches.csv")).read()
    b = open(os.path.join(bdir, "points", "p0000", "r0", "avalanches.csv")).read()
    check(a == b, "the healthy point's avalanches changed beside a replica that blew up")
    rows = list(csv.DictReader(open(os.path.join(bdir, "points.csv"))))
    check(rows[0]["complete"] == "1" and rows[0]["replicas_failed"] == "0", f"row 0: {rows[0]}")
    check(rows[1]["complete"] == "0" and rows[1]["replicas_failed"] == "1" and
          rows[1]["mean_avalanche"] == "nan", f"row 1: {rows[1]}")
    blow = os.path.join(bdir, "points", "p0001", "r0", "blowup.json")
    stamp = os.path.getmtime(blow)
    r = run(["sweep", bspec, "--ensemble", "2"], bdir)
    check(r.returncode == 1 and "2 already done, 0 to run" in r.stderr and
          "in an earlier session, not rerun" in r.stderr, f"rerun: {r.returncode}: {r.stderr}")
    check(os.path.getmtime(blow) == stamp, "the blown-up point was run again")
    # A replica that blows up after a counted avalanche keeps it in its point (issue 33). With
    # the first avalanche counted, a 30 m/s kinematic drive (SPEC's literal perturbation, at 50
    # times its 6 d / t_pert) drives two grains through each other in the first perturbation.
    # avalanches_per_point = 3 over 2 replicas: replica 0 runs 2 (it perturbs after its first and
    # blows up), replica 1 runs 1 (it is done before any perturbation). Both ways a sweep runs,
    # a child per run and one ensemble, pool the same two avalanches. The pooled statistics are
    # computed here from the replicas' own lists.
    pspec, pooled = tiny_sweep("sweep_pool", 'avalanches_per_point = 3\nreplicas = 2\n[sweep.set]\n'
                               '"protocol.count_first" = true\n"protocol.perturb_velocity" = 30\n'
                               '[[axis]]\nkey = "scene.gravity"\nvalues = [98.1]\n')
    lists = {}
    for how, extra in (("children", ["--jobs", "2", "--threads", "1"]), ("ensemble", ["--ensemble", "2"])):
        out = pooled + "_" + how
        shutil.rmtree(out, ignore_errors=True)
        r = run(["sweep", pspec, "--quiet"] + extra, out)
        check(r.returncode == 1 and "point 0 replica 0 (scene.gravity=98.1): blew up" in r.stderr,
              f"{how}: sweep with a replica that blows up: {r.returncode} {r.stderr}")
        sizes, own = [], {}
        for rep in (0, 1):
            d = os.path.join(out, "points", "p0000", f"r{rep}")
            rows_a = list(csv.DictReader(open(os.path.join(d, "avalanches.csv"))))
            own[rep] = [int(a["size"]) for a in rows_a if a["counted"] == "true"]
            sizes += own[rep]
            lists.setdefault(rep, []).append(open(os.path.join(d, "avalanches.csv")).read())
        blew = json.load(open(os.path.join(out, "points", "p0000", "r0", "blowup.json")))
        check(len(own[0]) == 1 and len(own[1]) == 1 and blew.get("avalanches_counted") == 1 and
              os.path.exists(os.path.join(out, "points", "p0000", "r1", "summary.json")),
              f"{how}: not one avalanche before the blow-up and one finished: {own} {blew}")
        x = list(csv.DictReader(open(os.path.join(out, "points.csv"))))[0]
        n = len(sizes)
        mean = sum(sizes) / n
        err = math.sqrt(sum((v - mean) ** 2 for v in sizes) / (n - 1) / n)
        check((x["replicas_done"], x["replicas_failed"], x["complete"], x["n_avalanches"],
               x["avalanches_target"], x["n_avalanches_failed"]) == ("1", "1", "0", "2", "3", "1") and
              abs(float(x["mean_avalanche"]) - mean) < 1e-12 * mean and
              abs(float(x["stderr_avalanche"]) - err) <= 1e-12 * err,
              f"{how}: the point with a blown-up replica: {x} against sizes {sizes}")
        # The fit takes it, with a warning that names it: beside two complete points written here.
        table = os.path.join(out, "points_for_fit.csv")
        text = open(os.path.join(out, "points.csv")).read().splitlines()
        cols = text[0].split(",")
        extra_rows = []
        for pi2, pi3, m in ((3.5, 4e-5, 40.0), (4.0, 2e-4, 90.0)):
            row = dict(zip(cols, text[1].split(",")))
            row.update(pi2=repr(pi2), pi3=repr(pi3), mean_avalanche=repr(m),
                       stderr_avalanche=repr(0.1 * m), complete="1")
            extra_rows.append(",".join(row[c] for c in cols))
        open(table, "w").write("\n".join(text + extra_rows) + "\n")
        r = run(["fit", table, "--json"])
        jf = json.loads(r.stdout) if r.returncode == 0 else {}
        named = table + ":2 (complete = 0: 2 of 3 counted avalanches, 1 replica failed)"
        check(r.returncode == 0 and jf["n_points"] == 3 and jf["points_incomplete"] == [named] and
              named in r.stderr and "warning" in r.stderr,
              f"{how}: fit of the table with the short point: {r.returncode} {r.stdout[-300:]} {r.stderr}")
    for rep, (a, b) in lists.items():
        check(a == b, f"replica {rep}: the ensemble's avalanches differ from the child's")
    # A run that dies (SIGKILL to the child, while its sweep lives) is a failed replica:
    # failed.json says so, and its point keeps the avalanches of its last checkpoint
    # (replicas_failed = 1, complete = 0). A rerun of the sweep resumes it and completes it.
    kspec, killed = tiny_sweep("sweep_killed", 'replicas = 1\n[sweep.set]\n"protocol.avalanches" = 8\n'
                               '[[axis]]\nkey = "scene.gravity"\nvalues = [98.1]\n')
    k_dir = os.path.join(killed, "points", "p0000", "r0")
    k_list = os.path.join(k_dir, "avalanches.csv")

    def counted_rows():
        try:
            return sum(1 for a in csv.DictReader(open(k_list)) if a["counted"] == "true")
        except (OSError, KeyError):
            return 0

    def children_of(pid):
        kids = []
        for e in os.listdir("/proc"):
            try:
                if e.isdigit() and int(open(f"/proc/{e}/stat").read().rsplit(")", 1)[1].split()[1]) == pid:
                    kids.append(int(e))
            except OSError:
                pass
        return kids

    p = subprocess.Popen([silodem, "sweep", kspec, "--quiet", "--out", killed, "--threads", "1",
                          "--checkpoint-every", "0.2"], stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while counted_rows() < 1 and p.poll() is None and time.time() - t0 < 300:
        time.sleep(0.05)
    kids = children_of(p.pid)
    for kid in kids:
        os.kill(kid, signal.SIGKILL)
    err = p.communicate(timeout=600)[1]
    check(len(kids) == 1 and p.returncode == 1 and "exit status 137" in err,
          f"sweep whose run was killed: {kids} {p.returncode} {err}")
    marked = json.load(open(os.path.join(k_dir, "failed.json"))) if os.path.exists(
        os.path.join(k_dir, "failed.json")) else {}
    check(marked.get("exit_status") == 137, f"failed.json of the killed run: {marked}")
    x = list(csv.DictReader(open(os.path.join(killed, "points.csv"))))[0]
    kept = counted_rows()
    check(kept >= 1 and (x["replicas_done"], x["replicas_failed"], x["complete"]) == ("0", "1", "0") and
          x["n_avalanches"] == str(kept) and x["n_avalanches_failed"] == str(kept),
          f"the killed run's point: {x}, {kept} counted avalanches at its checkpoint")
    r = run(["sweep", kspec, "--quiet", "--threads", "1"], killed)
    x = list(csv.DictReader(open(os.path.join(killed, "points.csv"))))[0]
    check(r.returncode == 0 and not os.path.exists(os.path.join(k_dir, "failed.json")) and
          (x["replicas_done"], x["replicas_failed"], x["complete"], x["n_avalanches"]) == ("1", "0", "1", "8") and
          json.load(open(os.path.join(k_dir, "summary.json"))).get("resumed_from_step", 0) > 0,
          f"rerun of the sweep with a killed run: {r.returncode} {r.stderr} {x}")
    # The ensemble sweep killed (SIGKILL) past a checkpoint wave, then rerun: it resumes.
    gcut = os.path.join(work, "sweep_ensemble_cut")
    shutil.rmtree(gcut, ignore_errors=True)
    p = subprocess.Popen([silodem, "sweep", spec, "--quiet", "--out", gcut, "--ensemble", "2",
                          "--checkpoint-every", "0.5"], start_new_session=True)
    ck = os.path.join(gcut, "points", "p0001", "r0", "checkpoint.h5")
    t0 = time.time()
    while not os.path.exists(ck) and time.time() - t0 < 300:
        time.sleep(0.2)
    time.sleep(1.0)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    check(os.path.exists(ck), "the ensemble wrote no checkpoint before the kill")
    r = run(["sweep", spec, "--quiet", "--ensemble", "2", "--checkpoint-every", "0.5"], gcut)
    check(r.returncode == 0, f"resumed ensemble sweep failed ({r.returncode}): {r.stderr}")
    rec = json.load(open(os.path.join(gcut, "points", "p0001", "r0", "ensemble.json")))
    check(rec["members"][1].get("resumed_from_step", 0) > 0, f"the rerun started afresh: {rec}")
    for k in (0, 1):
        a = open(os.path.join(full, "points", f"p{k:04d}", "r0", "avalanches.csv")).read()
        b = open(os.path.join(gcut, "points", f"p{k:04d}", "r0", "avalanches.csv")).read()
        check(a == b, f"point {k}: avalanches differ after the ensemble sweep's kill and resume")
    # The same sweep, killed (SIGKILL to the driver and its runs) part-way, then rerun.
    cut = os.path.join(work, "sweep_cut")
    shutil.rmtree(cut, ignore_errors=True)
    p = subprocess.Popen([silodem, "sweep", spec, "--quiet", "--out", cut, "--checkpoint-every", "0.5"],
                         start_new_session=True)
    first = os.path.join(cut, "points", "p0000", "r0", "summary.json")
    second = os.path.join(cut, "points", "p0001", "r0")
    t0 = time.time()
    # Into the second point, past its first checkpoint.
    while not os.path.exists(os.path.join(second, "checkpoint.h5")) and time.time() - t0 < 300:
        time.sleep(0.1)
    time.sleep(0.3)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    check(os.path.exists(first), "the first point did not finish before the kill")
    check(os.path.exists(os.path.join(second, "checkpoint.h5")), "no checkpoint of point 1 before the kill")
    check(not os.path.exists(os.path.join(second, "summary.json")), "the kill came too late to test")
    stamp = os.path.getmtime(first)
    r = run(["sweep", spec, "--quiet", "--checkpoint-every", "0.5"], cut)
    check(r.returncode == 0, f"resumed sweep failed ({r.returncode}): {r.stderr}")
    check(os.path.getmtime(first) == stamp, "the finished point was run again")
    s1 = json.load(open(os.path.join(second, "summary.json")))
    check(s1.get("resumed_from_step", 0) > 0, f"point 1 started afresh: {s1.get('resumed_from_step')}")
    for k in (0, 1):
        a = open(os.path.join(full, "points", f"p{k:04d}", "r0", "avalanches.csv")).read()
        b = open(os.path.join(cut, "points", f"p{k:04d}", "r0", "avalanches.csv")).read()
        check(a == b, f"point {k}: avalanches differ after the kill and resume")
    check(open(os.path.join(full, "points.csv")).read().split("wall_seconds")[0] ==
          open(os.path.join(cut, "points.csv")).read().split("wall_seconds")[0], "points.csv header")
    # Another sweep into the same directory is refused.
    other = spec.replace(".toml", "_other.toml")
    open(other, "w").write(open(spec).read().replace("150", "160"))
    r = run(["sweep", other, "--quiet"], cut)
    check(r.returncode == 2 and "another sweep" in r.stderr, f"foreign sweep: {r.stderr}")
    # The shipped reference sweeps parse, and every point's scene with them.
    for name, n in (("quasi2d_reference", 30), ("silo3d_reference", 40)):
        r = run(["sweep", os.path.join(source, "silo", "sweeps", name + ".toml"), "--dry-run"])
        check(r.returncode == 0, f"{name}: {r.stderr}")
        check(f"{n} points x 1 replicas" in r.stdout and r.stdout.count("  point ") == n,
              f"{name}: {r.stdout[:300]}")
    # An axis over several keys takes its entries together: 2 gravities x 2 (orifice, density)
    # pairs = 4 points, the last table fastest, each pair as written.
    zspec, _ = tiny_sweep("sweep_zip", '[[axis]]\nkey = "scene.gravity"\nvalues = [98.1, 150]\n'
                          '[[axis]]\nkeys = ["scene.orifice_diameter", "grain_material.density"]\n'
                          'values = [[0.025, 1500], [0.03, 2000]]\n')
    r = run(["sweep", zspec, "--dry-run"])
    lines = [l.split(":", 1)[1].split() for l in r.stdout.splitlines() if l.startswith("  point ")]
    # Each point's settle threshold, in J and over its N m g d (the density and g of the point).
    per_weight = [1e-6 / (200 * rho * math.pi / 6 * 0.01 ** 3 * g * 0.01)
                  for g in (98.1, 150) for rho in (1500, 2000)]
    said = [float(l.split("=")[1].split()[0]) for l in r.stdout.splitlines()
            if l.startswith("    settle below 1e-06 J = ")]
    check(len(said) == 4 and all(abs(a - b) < 0.006 * b for a, b in zip(said, per_weight)),
          f"dry run's settle thresholds per weight: {said} against {per_weight}")
    want = [[f"scene.gravity={g}", f"scene.orifice_diameter={d}", f"grain_material.density={rho}"]
            for g in ("98.1", "150") for d, rho in (("0.025", "1500"), ("0.03", "2000"))]
    check(r.returncode == 0 and lines == want, f"zipped axis dry run: {r.stdout} {r.stderr}")
    # Replicas per axis value sharing each point's avalanches: point 1 runs two replicas of 3
    # and 2 avalanches; each is the run its scene says (seed 7 + 1000 k + r, its share).
    sspec, share = tiny_sweep("sweep_share", 'avalanches_per_point = 5\n[[axis]]\nkey = "scene.gravity"\n'
                              'values = [98.1, 150]\nreplicas = [1, 2]\n')
    r = run(["sweep", sspec, "--dry-run"])
    check(r.returncode == 0 and "2 points, 1-2 replicas each (by scene.gravity) = 3 runs" in r.stdout
          and "(2 replicas of 2-3 avalanches)" in r.stdout, f"shared dry run: {r.stdout} {r.stderr}")
    r = run(["sweep", sspec, "--quiet", "--jobs", "2", "--threads", "1"], share)
    check(r.returncode == 0, f"shared sweep failed ({r.returncode}): {r.stderr}")
    rows = list(csv.DictReader(open(os.path.join(share, "points.csv"))))
    check([(x["replicas_done"], x["n_avalanches"]) for x in rows] == [("1", "5"), ("2", "5")],
          f"shared points.csv: {rows}")
    # A rerun of the finished sweep runs nothing; asked for more threads than there are cores
    # it says so, and with one thread it does not.
    cores = os.cpu_count()
    r = run(["sweep", sspec, "--jobs", "1", "--threads", str(cores + 1)], share)
    check(r.returncode == 0 and "0 to run" in r.stderr and
          f"want {cores + 1} cores; this machine has {cores}" in r.stderr,
          f"oversubscribed rerun ({r.returncode}): {r.stderr}")
    r = run(["sweep", sspec, "--jobs", "1", "--threads", "1"], share)
    check(r.returncode == 0 and "0 to run" in r.stderr and "warning" not in r.stderr,
          f"rerun on one thread ({r.returncode}): {r.stderr}")
    # A member's summary.json cut short (a full disk, a crash of the machine): the rerun names
    # the file and stops with exit 2, not an abort.
    member = os.path.join(share, "points", "p0000", "r0", "summary.json")
    whole = open(member).read()
    open(member, "w").write(whole[:len(whole) // 2])
    r = run(["sweep", sspec, "--quiet", "--jobs", "1", "--threads", "1"], share)
    check(r.returncode == 2 and member in r.stderr and "not valid JSON" in r.stderr,
          f"a damaged member summary ({r.returncode}): {r.stderr}")
    open(member, "w").write(whole)
    # Its avalanches.csv cut to one row: the table would pool a shorter list; it is refused.
    listing = os.path.join(share, "points", "p0000", "r0", "avalanches.csv")
    rows_text = open(listing).read()
    open(listing, "w").write("".join(rows_text.splitlines(keepends=True)[:2]))
    r = run(["sweep", sspec, "--quiet", "--jobs", "1", "--threads", "1"], share)
    check(r.returncode == 2 and listing in r.stderr and "summary.json says" in r.stderr,
          f"a member's cut avalanche list ({r.returncode}): {r.stderr}")
    open(listing, "w").write(rows_text)
    own = []
    for rep, n in ((0, 3), (1, 2)):
        s = json.load(open(os.path.join(share, "points", "p0001", f"r{rep}", "summary.json")))
        check(s["n_avalanches"] == n, f"point 1 replica {rep}: {s['n_avalanches']} avalanches, not {n}")
        own.append(s["simulated_time"])
    check(abs(float(rows[1]["simulated_seconds"]) - sum(own)) < 1e-9 * sum(own) and
          abs(float(rows[1]["longest_replica_seconds"]) - max(own)) < 1e-9 * max(own),
          f"point 1 cost columns {rows[1]} against its replicas' {own}")
    alone = os.path.join(work, "sweep_share_alone")
    shutil.rmtree(alone, ignore_errors=True)
    r = run(["run", tiny_silo, "--quiet", "--set", "scene.gravity=150", "--set", "protocol.seed=1008",
             "--set", "protocol.avalanches=2"], alone)
    check(r.returncode == 0, f"run alone failed: {r.stderr}")
    check(open(os.path.join(alone, "avalanches.csv")).read() ==
          open(os.path.join(share, "points", "p0001", "r1", "avalanches.csv")).read(),
          "point 1 replica 1 is not the run of its seed and share")
    # Bad sweep files name the key.
    for bad, must in (('[[axis]]\nkey = "scene.gravity"\nvalues = [98.1, 150]\n', "[sweep]"),
                      (f'[sweep]\nbase = "{tiny_silo}"\nreplica = 2\n', "sweep.replica"),
                      (f'[sweep]\nbase = "{tiny_silo}"\n[[axis]]\nkey = "scene.gravty"\nvalues = [1, 2]\n',
                       "scene.gravty"),
                      (f'[sweep]\nbase = "{tiny_silo}"\n[[axis]]\nkey = "scene.gravity"\nfrom = 1\nto = 9\n',
                       "count"),
                      (f'[sweep]\nbase = "{tiny_silo}"\n[[axis]]\nkey = "scene.gravity"\nvalues = [98.1, 150]\n'
                       'replicas = [1]\n', "axis[0].replicas"),
                      (f'[sweep]\nbase = "{tiny_silo}"\navalanches_per_point = 4\n[sweep.set]\n'
                       '"protocol.avalanches" = 3\n', "keep one"),
                      (f'[sweep]\nbase = "{tiny_silo}"\navalanches_per_point = 1\n[[axis]]\n'
                       'key = "scene.gravity"\nvalues = [98.1, 150]\nreplicas = [1, 2]\n', "fewer than its 2"),
                      (f'[sweep]\nbase = "{tiny_silo}"\nreplicas = 2\n[[axis]]\n'
                       'key = "scene.gravity"\nvalues = [98.1, 150]\nreplicas = [1, 2]\n', "keep one"),
                      # A key fixed and swept, or swept twice: the later one would win unseen.
                      (f'[sweep]\nbase = "{tiny_silo}"\n[sweep.set]\n"scene.gravity" = 50\n[[axis]]\n'
                       'key = "scene.gravity"\nvalues = [98.1, 150]\n', "swept by axis[0]"),
                      (f'[sweep]\nbase = "{tiny_silo}"\n[[axis]]\nkey = "scene.gravity"\nvalues = [98.1]\n'
                       '[[axis]]\nkey = "scene.gravity"\nvalues = [150]\n', "axis[0] and axis[1] both"),
                      (f'[sweep]\nbase = "{tiny_silo}"\n[[axis]]\nkey = "protocol.seed"\nvalues = [1, 2]\n',
                       "axis[0] sweeps protocol.seed"),
                      (f'[sweep]\nbase = "{tiny_silo}"\n[sweep.set]\n"protocol.seed" = 3\n', "set sweep.seed instead"),
                      # Axes over several keys: one value per key in every entry, no range.
                      (f'[sweep]\nbase = "{tiny_silo}"\n[[axis]]\nkeys = ["scene.gravity", "grain_material.density"]\n'
                       'values = [[98.1, 1500], [150]]\n', "axis[0].values[1]: must be an array of 2 values"),
                      (f'[sweep]\nbase = "{tiny_silo}"\n[[axis]]\nkeys = ["scene.gravity"]\nvalues = [[98.1]]\n',
                       "two or more"),
                      (f'[sweep]\nbase = "{tiny_silo}"\n[[axis]]\nkeys = ["scene.gravity", "grain_material.density"]\n'
                       'from = 1\nto = 2\ncount = 2\n', "not a range"),
                      (f'[sweep]\nbase = "{tiny_silo}"\n[[axis]]\nkey = "scene.gravity"\nkeys = ["scene.gravity", '
                       '"grain_material.density"]\nvalues = [[98.1, 1500]]\n', "not both"),
                      (f'[sweep]\nbase = "{tiny_silo}"\n[sweep.set]\n"grain_material.density" = 1500\n[[axis]]\n'
                       'keys = ["scene.gravity", "grain_material.density"]\nvalues = [[98.1, 1500]]\n',
                       "swept by axis[0]"),
                      # A point whose fixed step is above its own limit stops the sweep before
                      # any run (E = 1e10 Pa: the tiny silo's 1e-5 s is too large).
                      (f'[sweep]\nbase = "{tiny_silo}"\n[[axis]]\nkey = "grain_material.youngs_modulus"\n'
                       'values = [1e8, 1e10]\n', "point 1 (grain_material.youngs_modulus=10000000000)")):
        open(other, "w").write(bad)
        shutil.rmtree(os.path.join(work, "sweep_bad"), ignore_errors=True)
        r = run(["sweep", other, "--quiet"], os.path.join(work, "sweep_bad"))
        check(r.returncode == 2 and must in r.stderr, f"bad sweep ({must}): {r.returncode} {r.stderr}")
        check(not os.path.exists(os.path.join(work, "sweep_bad", "points")),
              f"bad sweep ({must}): a point ran")


def info():
    r = run(["info"])
    check(r.returncode == 0, "info failed")
    check("Kokkos version: 4." in r.stdout, "no Kokkos version")
    check("default execution space:" in r.stdout, "no execution space")
    # Which Kokkos, and from where (an install, or the archive built with silodem).
    origin = [l for l in r.stdout.splitlines() if l.startswith("Kokkos build: Kokkos 4.")]
    check(len(origin) == 1 and (", installed, " in origin[0] or ", built here from " in origin[0]),
          f"Kokkos origin line: {origin}")
    shipped = [l.split(":", 1)[1].strip() for l in r.stdout.splitlines()
               if l.startswith("shipped files:")]
    check(len(shipped) == 1 and os.path.isfile(os.path.join(shipped[0], "plots", "plot_sweep.py")),
          f"shipped files line: {shipped}")
    isa = [l.split(":", 1)[1].strip() for l in r.stdout.splitlines()
           if l.startswith("host instruction set:")]
    check(len(isa) == 1 and (isa[0] == "compiler default" or isa[0].startswith("-march=")),
          f"host instruction set line: {isa}")
    # A user who has not set OMP_PROC_BIND gets no Kokkos warning on every start, and the
    # binding the OpenMP runtime reports is the one asked for.
    if "OpenMP" in r.stdout.split("default execution space:", 1)[1].splitlines()[0]:
        env = {k: v for k, v in os.environ.items() if k not in ("OMP_PROC_BIND", "OMP_PLACES")}
        r = subprocess.run([silodem, "info"], capture_output=True, text=True, env=env)
        check(r.returncode == 0 and "WARNING" not in r.stderr,
              f"info without OMP_PROC_BIND: {r.returncode} {r.stderr}")
        check("OpenMP thread binding: false" in r.stdout, "unset binding not reported as false")
        env["OMP_PROC_BIND"] = "spread"
        r = subprocess.run([silodem, "info"], capture_output=True, text=True, env=env)
        check("OpenMP thread binding: spread" in r.stdout, f"spread binding: {r.stdout}")


os.makedirs(work, exist_ok=True)
def ensemble():
    """Three tiny silos as one ensemble (their own orifice, gravity and seed): each replica's
    avalanche list is byte for byte the one the same silo gives alone; bad lists are refused."""
    ens = os.path.join(work, "ensemble")
    shutil.rmtree(ens, ignore_errors=True)
    orifice = [0.025, 0.03, 0.025]
    gravity = [98.1, 98.1, 60.0]
    common = ["--set", "protocol.avalanches=2"]
    r = run(["run", tiny_silo, "--quiet", "--replicas", "3",
             "--set", f"scene.orifice_diameter={orifice}", "--set", f"scene.gravity={gravity}"]
            + common, ens)
    check(r.returncode == 0, f"ensemble failed ({r.returncode}): {r.stderr}")
    e = json.load(open(os.path.join(ens, "ensemble.json")))
    check(e["replicas"] == 3 and e["complete"] is True, f"ensemble.json: {e}")
    check(e["particle_steps_per_second"] > 0, "no aggregate rate")
    for k in range(3):
        m = e["members"][k]
        check(m["seed"] == 7 + k, f"replica {k} seed {m['seed']} (scene seed 7 + k)")
        d = os.path.join(ens, f"replica_{k:03d}")
        s = json.load(open(os.path.join(d, "summary.json")))
        check(s["complete"] is True and s["n_avalanches"] == 2, f"replica {k}: {s.get('stop_reason')}")
        check(abs(s["pi2"] - orifice[k] / 0.01) < 1e-12 and s["gravity"] == gravity[k],
              f"replica {k} ran the wrong point")
        check(s["replica"] == k and s["replicas"] == 3, "summary does not name its replica")
        alone = os.path.join(work, f"ensemble_alone_{k}")
        shutil.rmtree(alone, ignore_errors=True)
        r = run(["run", tiny_silo, "--quiet", "--set", f"scene.orifice_diameter={orifice[k]}",
                 "--set", f"scene.gravity={gravity[k]}", "--set", f"protocol.seed={7 + k}"]
                + common, alone)
        check(r.returncode == 0, f"replica {k} alone failed: {r.stderr}")
        a = open(os.path.join(alone, "avalanches.csv")).read()
        b = open(os.path.join(d, "avalanches.csv")).read()
        check(a == b, f"replica {k}: the ensemble's avalanches differ from the silo alone:\n{b}\n{a}")
        sa = json.load(open(os.path.join(alone, "summary.json")))
        check(sa["steps"] == s["steps"], f"replica {k}: steps differ from the silo alone")
    # On a grid of 20 steps (protocol.align_steps) every replica still gives its avalanches
    # alone on that grid, and the ensemble stops only on grid steps: at most one advance call
    # per 20 steps, where the exact protocol needs one for each replica's chunk end.
    grid = os.path.join(work, "ensemble_grid")
    shutil.rmtree(grid, ignore_errors=True)
    aligned = common + ["--set", "protocol.align_steps=20"]
    r = run(["run", tiny_silo, "--quiet", "--replicas", "3",
             "--set", f"scene.orifice_diameter={orifice}", "--set", f"scene.gravity={gravity}"]
            + aligned, grid)
    check(r.returncode == 0, f"aligned ensemble failed ({r.returncode}): {r.stderr}")
    g = json.load(open(os.path.join(grid, "ensemble.json")))
    calls, exact_calls = g["host"]["advance_calls"], e["host"]["advance_calls"]
    check(calls <= g["steps"] // 20 + 1, f"aligned ensemble: {calls} advance calls in {g['steps']} steps")
    check(calls < exact_calls, f"aligned ensemble: {calls} advance calls, not fewer than {exact_calls}")
    check(g["host"]["member_turns"] >= calls, f"aligned ensemble: {g['host']}")
    k = 2
    alone = os.path.join(work, "ensemble_grid_alone")
    shutil.rmtree(alone, ignore_errors=True)
    r = run(["run", tiny_silo, "--quiet", "--set", f"scene.orifice_diameter={orifice[k]}",
             "--set", f"scene.gravity={gravity[k]}", "--set", f"protocol.seed={7 + k}"] + aligned, alone)
    check(r.returncode == 0, f"replica {k} alone on the grid failed: {r.stderr}")
    a = open(os.path.join(alone, "avalanches.csv")).read()
    b = open(os.path.join(grid, f"replica_{k:03d}", "avalanches.csv")).read()
    check(a == b, f"replica {k} on the grid: the ensemble's avalanches differ from alone:\n{b}\n{a}")
    s = json.load(open(os.path.join(alone, "summary.json")))
    check(s["align_steps"] == 20 and s["steps"] % 20 == 0, f"alone on the grid: {s['steps']} steps")
    # Stopped part-way (every replica checkpoints at the end of its next chunk), then resumed:
    # the same avalanches. One replica's checkpoint also continues alone. A fourth replica,
    # forced to 1.9 Rayleigh times, blows up in its fill: it is frozen and reported in its own
    # directory, the others go on as if it had never been there, and the resume leaves it be.
    cut = os.path.join(work, "ensemble_cut")
    shutil.rmtree(cut, ignore_errors=True)
    args = ["run", tiny_silo, "--quiet", "--replicas", "4", "--stop-after-steps", "45000",
            "--set", f"scene.orifice_diameter={orifice + [0.025]}",
            "--set", f"scene.gravity={gravity + [98.1]}",
            "--set", "run.timestep=[1e-5, 1e-5, 1e-5, 2e-4]", "--set", "run.force_timestep=true"
            ] + common
    r = run(args, cut)
    check(r.returncode == 4, f"stopped ensemble with a blow-up: exit {r.returncode}, not 4: {r.stderr}")
    for k in range(3):
        check(os.path.exists(os.path.join(cut, f"replica_{k:03d}", "checkpoint.h5")),
              f"replica {k}: no checkpoint")
    # Stopped and blown-up replicas have no summary.json, and still their seed and list count.
    stopped = json.load(open(os.path.join(cut, "ensemble.json")))
    check([mb.get("seed") for mb in stopped["members"]] == [7, 8, 9, 10] and
          all(mb.get("neighbour_rebuilds", 0) > 0 for mb in stopped["members"]),
          f"stopped ensemble.json members: {stopped['members']}")
    blown = os.path.join(cut, "replica_003")
    check(not os.path.exists(os.path.join(blown, "summary.json")), "the blown-up replica wrote a summary")
    info = json.load(open(os.path.join(blown, "blowup.json")))
    check(info["replica"] == 3 and info["cause"] in ("non_finite", "overlap", "energy_jump"), f"{info}")
    check(0 < info["step"] < 1000, f"blow-up at step {info['step']}: not the forced step's")
    e = json.load(open(os.path.join(cut, "ensemble.json")))
    check(e["replicas_blown_up"] == 1 and e["members"][3].get("blew_up") is True and
          "numerical blow-up" in e["members"][3]["stop_reason"], f"ensemble.json: {e['members'][3]}")
    import h5py
    with h5py.File(os.path.join(blown, "blowup.h5"), "r") as f:
        g = f["snapshots/0"]
        check(g.attrs["step"] == info["step"] and "contacts" in g, "blowup.h5 is not the blow-up")
        ids = set(g["id"][:].tolist())
        check(all(i in ids for i in info["grain_ids"]), "named grains missing from blowup.h5")
    stamp = os.path.getmtime(os.path.join(blown, "blowup.json"))
    alone_cut = os.path.join(work, "ensemble_cut_alone")
    shutil.rmtree(alone_cut, ignore_errors=True)
    shutil.copytree(cut, alone_cut)
    r = run(["resume", cut, "--quiet"])
    check(r.returncode == 4, f"resumed ensemble: exit {r.returncode}, not 4: {r.stderr}")
    e = json.load(open(os.path.join(cut, "ensemble.json")))
    check(all(e["members"][k]["complete"] for k in range(3)) and e["complete"] is False,
          f"resumed ensemble: {e.get('stop_reason')}")
    check(os.path.getmtime(os.path.join(blown, "blowup.json")) == stamp and
          not os.path.exists(os.path.join(blown, "summary.json")), "the blown-up replica was rerun")
    r = run(["resume", os.path.join(alone_cut, "replica_001"), "--quiet"])
    check(r.returncode == 0, f"replica 1 resumed alone: exit {r.returncode}: {r.stderr}")
    for k in range(3):
        a = open(os.path.join(work, f"ensemble_alone_{k}", "avalanches.csv")).read()
        b = open(os.path.join(cut, f"replica_{k:03d}", "avalanches.csv")).read()
        check(a == b, f"replica {k}: avalanches differ after the ensemble's stop and resume")
        check(not os.path.exists(os.path.join(cut, f"replica_{k:03d}", "checkpoint.h5")),
              f"replica {k}: checkpoint left behind")
    b = open(os.path.join(alone_cut, "replica_001", "avalanches.csv")).read()
    check(b == open(os.path.join(work, "ensemble_alone_1", "avalanches.csv")).read(),
          "replica 1 resumed alone differs")
    # Bad lists: wrong length; a value the replicas cannot differ in.
    for args, words in [(["--replicas", "2", "--set", "scene.gravity=[1, 2, 3]"],
                         ["scene.gravity", "3 values for 2 replicas"]),
                        (["--replicas", "2", "--set", "scene.width=[0.12, 0.2]"],
                         ["replica 1", "scene.width = 0.2", "domain"]),
                        (["--replicas", "2", "--set", "scene.grain_diameter=[0.01, 0.011]"],
                         ["replica 1", "scene.grain_diameter = 0.011"]),
                        (["--replicas", "2", "--set", "run.timestep=[1e-5, 1e-3]"],
                         ["replica 1", "run.timestep"])]:
        out = os.path.join(work, "ensemble_bad")
        shutil.rmtree(out, ignore_errors=True)
        r = run(["run", tiny_silo, "--quiet"] + args, out)
        check(r.returncode == 2, f"{args}: exit {r.returncode}, expected 2")
        check(all(w in r.stderr for w in words), f"{args}: message lacks {words}: {r.stderr}")
        check(not os.path.exists(os.path.join(out, "ensemble.json")), f"{args}: wrote outputs")
    # `silodem ensemble A B` stopped: the command to go on is the same ensemble (a resume of A
    # would run A alone); one directory given twice is refused.
    pair = [os.path.join(work, f"ensemble_pair_{k}") for k in range(2)]
    for d in pair:
        shutil.rmtree(d, ignore_errors=True)
        os.makedirs(d)
        shutil.copy(tiny_silo, os.path.join(d, "scene.toml"))
    r = run(["ensemble"] + pair + ["--stop-after-steps", "2000"])
    check(r.returncode == 0 and f"continue with: silodem ensemble {pair[0]} {pair[1]}" in r.stderr,
          f"stopped ensemble of two directories: {r.returncode} {r.stderr}")
    r = run(["ensemble", pair[0], pair[0] + "/"])
    check(r.returncode == 2 and "given twice" in r.stderr, f"ensemble D D: {r.returncode} {r.stderr}")
    # An ensemble of a particle scene: said so, not an error about the seeds it adds.
    for extra in ([], ["--set", 'scene.kind="particles"']):
        scene = example if not extra else tiny_silo
        r = run(["run", scene, "--quiet", "--replicas", "2"] + extra, os.path.join(work, "ensemble_bad"))
        check(r.returncode == 2 and "an ensemble is of silo scenes" in r.stderr,
              f"--replicas on a particle scene {extra}: {r.returncode} {r.stderr}")


{"outputs": outputs, "bad_input": bad_input, "info": info, "reproducible": reproducible,
 "silo": silo, "blowup": blowup, "accuracy": accuracy,
 "analysis": analysis, "sweep": sweep, "ensemble": ensemble}[mode]()
if failures:
    sys.exit(f"{len(failures)} check(s) failed")
print("ok")
