#!/usr/bin/env python3
"""Side-by-side settle-phase benchmark: silodem against LIGGGHTS on the same silo scene.

LIGGGHTS runs the reference deck (fill, then settle) and writes the state at the end of the
fill. silodem starts from that exact state (positions, velocities, angular velocities) with
the same walls, time step, contact model, materials and skin, and runs the same number of
settle steps. The two are run alternately, one at a time, so machine noise hits both alike.

LIGGGHTS is not part of silodem: point --liggghts at a binary built elsewhere (see
../shared/peers/liggghts/README.md).

usage: compare_liggghts.py --liggghts BIN --deck DECK --silodem BIN --work DIR
                           [--ranks 2] [--threads 2] [--pairs 3] [--skin 0.2] [--profile]

DECK is in.silo3d or in.silo2d. Prints a table and writes DIR/compare.json.
"""
import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys

# The reference scenes, as the decks build them (shared/peers/liggghts/README.md).
SCENES = {
    "3d": dict(d=0.092, rho=2500.0, dt=1.0e-4, nfill=25000, nsettle=10000, grains=16000,
               domain_min=[-1.0902, -1.0902, -0.46], domain_max=[1.0902, 1.0902, 5.9984],
               walls=[dict(type="cylinder", point=[0, 0, 0], axis=[0, 0, 1], radius=0.9982),
                      dict(type="plane", point=[0, 0, 0], normal=[0, 0, 1])]),
    "2d": dict(d=0.01, rho=1500.0, dt=1.25e-5, nfill=100000, nsettle=40000, grains=2500,
               domain_min=[-0.005, -0.005, -0.05], domain_max=[0.407, 0.016, 0.65],
               walls=[dict(type="plane", point=[0, 0, 0], normal=[1, 0, 0]),
                      dict(type="plane", point=[0.402, 0, 0], normal=[-1, 0, 0]),
                      dict(type="plane", point=[0, 0, 0], normal=[0, 1, 0]),
                      dict(type="plane", point=[0, 0.011, 0], normal=[0, -1, 0]),
                      dict(type="plane", point=[0, 0, 0], normal=[0, 0, 1])]),
}


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


def write_scene(path, scene, skin, duration):
    lines = ["# Settle phase of the LIGGGHTS reference deck, from its fill-end state.",
             "[scene]", 'kind = "particles"', "gravity = [0, 0, -9.81]",
             f"domain = {{min = {toml_value(scene['domain_min'])}, max = "
             f"{toml_value(scene['domain_max'])}, periodic = [false, false, true]}}",
             'grains_file = "fill_end.csv"', ""]
    for table in ("grain_material", "wall_material"):
        lines += [f"[{table}]", f"density = {scene['rho']}", "youngs_modulus = 1e8",
                  "poisson_ratio = 0.3", "restitution = 0.9", "friction = 0.5", ""]
    for w in scene["walls"]:
        lines.append("[[walls]]")
        lines += [f"{k} = {toml_value(v)}" for k, v in w.items()]
        lines.append("")
    lines += ["[run]", f"duration = {duration!r}", f"timestep = {scene['dt']!r}",
              f"skin = {skin!r}", ""]
    with open(path, "w") as f:
        f.write("\n".join(lines))


def dump_to_csv(dump, csv):
    with open(dump) as f:
        lines = f.read().splitlines()
    header = next(i for i, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
    cols = lines[header].split()[2:]
    idx = {c: k for k, c in enumerate(cols)}
    with open(csv, "w") as out:
        out.write("id,diameter,x,y,z,vx,vy,vz,wx,wy,wz\n")
        for l in lines[header + 1:]:
            v = l.split()
            if not v:
                continue
            g = lambda c: v[idx[c]]
            out.write(",".join([g("id"), repr(2 * float(g("radius"))), g("x"), g("y"), g("z"),
                                g("vx"), g("vy"), g("vz"), g("omegax"), g("omegay"),
                                g("omegaz")]) + "\n")
    return len(lines) - header - 1


def run_liggghts(args, deck, workdir):
    cmd = ["mpirun", "--allow-run-as-root", "-np", str(args.ranks), args.liggghts, "-in", deck,
           "-var", "ndis", "0", "-log", "log.lammps"]
    r = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"LIGGGHTS failed:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms",
                       r.stdout)
    if len(loops) < 2:
        sys.exit("no settle Loop time in the LIGGGHTS output")
    t, _, n, atoms = loops[1]  # fill, settle, discharge
    return int(atoms) * int(n) / float(t), float(t) * 1e3 / int(n), settle_breakdown(r.stdout, int(n))


def settle_breakdown(stdout, steps):
    """LIGGGHTS's own split of the settle loop (averaged over ranks), in microseconds per step."""
    blocks = re.split(r"Loop time of ", stdout)
    if len(blocks) < 3:
        return {}
    times = re.findall(r"^(\w+)\s+time \(%\) = ([0-9.eE+-]+) \(", blocks[2], re.M)
    return {name: 1e6 * float(t) / steps for name, t in times}


def silodem_profile(args, scene_toml, out):
    """One more silodem run with --profile: time per kernel, in microseconds per step."""
    env = dict(os.environ, OMP_NUM_THREADS=str(args.threads), OMP_PROC_BIND="false")
    r = subprocess.run([args.silodem, "run", scene_toml, "--quiet", "--overwrite", "--profile",
                        "--out", out], env=env, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"silodem failed:\n{r.stderr}")
    steps = json.load(open(os.path.join(out, "summary.json")))["steps"]
    kernels = {}
    for name, seconds in re.findall(r"^\s+(\S+)\s+([0-9.eE+-]+) s\s", r.stderr, re.M):
        kernels[name] = 1e6 * float(seconds) / steps
    return kernels


def run_silodem(args, scene_toml, out):
    env = dict(os.environ, OMP_NUM_THREADS=str(args.threads), OMP_PROC_BIND="false")
    r = subprocess.run([args.silodem, "run", scene_toml, "--quiet", "--overwrite", "--out", out], env=env,
                       capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"silodem failed:\n{r.stderr}")
    s = json.load(open(os.path.join(out, "summary.json")))
    return s["particle_steps_per_second"], 1e3 * s["compute_seconds"] / s["steps"], s


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--liggghts", required=True)
    ap.add_argument("--deck", required=True)
    ap.add_argument("--silodem", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--skin", type=float, default=0.2, help="silodem skin in diameters")
    ap.add_argument("--profile", action="store_true",
                    help="after the pairs, one silodem run with --profile; print it beside "
                         "LIGGGHTS's own split of its settle loop")
    args = ap.parse_args()
    kind = "3d" if "3d" in os.path.basename(args.deck) else "2d"
    scene = SCENES[kind]
    os.makedirs(args.work, exist_ok=True)

    # A copy of the deck that also writes the fill-end state at full precision.
    text = open(args.deck).read()
    fill_run = re.search(r"^run\s+\$\{nfill\}.*$", text, re.M)
    cols = "id x y z vx vy vz omegax omegay omegaz radius"
    fmt = "%d" + " %.17g" * 10
    text = (text[:fill_run.end()] + f'\nwrite_dump all custom fill_end.dump {cols} modify sort id '
            f'format "{fmt}"\n' + text[fill_run.end():])
    deck = os.path.join(args.work, os.path.basename(args.deck) + ".compare")
    with open(deck, "w") as f:
        f.write(text)

    lig, sil, lig_split = [], [], []
    for k in range(args.pairs):
        rate, ms, split = run_liggghts(args, deck, args.work)
        lig.append((rate, ms))
        lig_split.append(split)
        print(f"pair {k}: LIGGGHTS {args.ranks} ranks  {rate:.4g} particle-steps/s  {ms:.3f} ms/step",
              flush=True)
        if k == 0:
            n = dump_to_csv(os.path.join(args.work, "fill_end.dump"), os.path.join(args.work, "fill_end.csv"))
            write_scene(os.path.join(args.work, "settle.toml"), scene, args.skin,
                        scene["nsettle"] * scene["dt"])
            print(f"        fill-end state: {n} grains", flush=True)
        rate, ms, summary = run_silodem(args, os.path.join(args.work, "settle.toml"),
                                        os.path.join(args.work, f"silodem_{k}"))
        sil.append((rate, ms))
        print(f"pair {k}: silodem {args.threads} threads {rate:.4g} particle-steps/s  {ms:.3f} ms/step "
              f"({summary['steps']} steps, {summary['neighbour_rebuilds']} rebuilds)", flush=True)
    med = lambda v: statistics.median(x[0] for x in v)
    profile = {}
    if args.profile:
        # After the pairs, so that the fenced kernel timer never touches a timed run.
        profile = silodem_profile(args, os.path.join(args.work, "settle.toml"),
                                  os.path.join(args.work, "silodem_profile"))
        names = sorted({k for s in lig_split for k in s})
        print("LIGGGHTS's split of the settle loop (us per step, median of the pairs): " +
              ", ".join(f"{k} {statistics.median(s.get(k, 0.0) for s in lig_split):.1f}"
                        for k in names))
        print("silodem --profile (us per step): " +
              ", ".join(f"{k.removeprefix('silodem::')} {v:.1f}"
                        for k, v in sorted(profile.items(), key=lambda kv: -kv[1])[:8]))
    result = dict(scene=kind, ranks=args.ranks, threads=args.threads, skin=args.skin,
                  liggghts_particle_steps_per_second=[x[0] for x in lig],
                  silodem_particle_steps_per_second=[x[0] for x in sil],
                  ratio_of_medians=med(sil) / med(lig),
                  ratio_of_best=max(x[0] for x in sil) / max(x[0] for x in lig),
                  liggghts_settle_split_us_per_step=lig_split,
                  silodem_profile_us_per_step=profile)
    json.dump(result, open(os.path.join(args.work, "compare.json"), "w"), indent=2)
    print(f"settle {kind}: silodem/LIGGGHTS = {result['ratio_of_medians']:.2f} (medians), "
          f"{result['ratio_of_best']:.2f} (best of each)")


if __name__ == "__main__":
    main()
