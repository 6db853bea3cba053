#!/usr/bin/env python3
"""Checks silo/data/literature_materials.csv: every pi3 equals rho g d / E (g = 9.81 m/s^2)
recomputed from the row's own cells (0 for E = inf, empty for an empty density); and, where
the source table ../shared/data/literature_materials_source.csv beside the repository exists,
that the shipped rows are the source's rows (none lost, none added, cells unchanged, same
order) and the table is what make_literature_materials.py writes. Without the source only the
comparison is skipped, and said so.

usage: check_literature_materials.py SOURCE_DIR [--source CSV]
"""
import collections
import csv
import math
import subprocess
import sys
import tempfile
from pathlib import Path

repo = Path(sys.argv[1]).resolve()
source = (Path(sys.argv[sys.argv.index("--source") + 1]) if "--source" in sys.argv
          else repo.parent / "shared" / "data" / "literature_materials_source.csv")
shipped = repo / "silo" / "data" / "literature_materials.csv"
COLUMNS = ["material", "grain_diameter_m", "density_kg_m3", "density_estimated",
           "youngs_modulus_pa", "youngs_modulus_estimated", "friction", "reference", "year",
           "system", "citation"]
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
        print("FAIL:", what)


def read(path):
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames), list(reader)


header, rows = read(shipped)
check(header == COLUMNS + ["pi3"], f"{shipped.name} columns: {header}")
check(len(rows) > 0, f"{shipped.name} has no rows")

# pi3 from the row's own cells, written independently of the generator.
for line, r in enumerate(rows, start=2):
    where = f"{shipped.name}:{line} ({r['material']}, {r['reference']} {r['year']})"
    E = float(r["youngs_modulus_pa"])
    if math.isinf(E):
        check(r["pi3"] == "0", f"{where}: E = inf but pi3 = {r['pi3']!r}, not 0")
        continue
    if r["density_kg_m3"] == "":
        check(r["pi3"] == "", f"{where}: no density but pi3 = {r['pi3']!r}")
        continue
    want = float(r["density_kg_m3"]) * 9.81 * float(r["grain_diameter_m"]) / E
    try:
        got = float(r["pi3"])
    except ValueError:
        check(False, f"{where}: pi3 = {r['pi3']!r} is not a number")
        continue
    check(want > 0 and abs(got - want) <= 1e-12 * want,
          f"{where}: pi3 = {r['pi3']}, rho g d / E = {want!r}")
print(f"pi3 recomputed on {len(rows)} rows of {shipped}")

if not source.exists():
    print(f"source comparison skipped: {source} absent (pi3 checks done)")
else:
    src_header, src_rows = read(source)
    check(src_header == COLUMNS, f"source columns: {src_header}")
    key = lambda r: tuple(r[c] for c in src_header)  # noqa: E731
    ours, theirs = [key(r) for r in rows], [key(r) for r in src_rows]
    lost = collections.Counter(theirs) - collections.Counter(ours)
    added = collections.Counter(ours) - collections.Counter(theirs)
    check(not lost, f"rows of the source missing from {shipped.name}: {list(lost)}")
    check(not added, f"rows of {shipped.name} not in the source: {list(added)}")
    check(ours == theirs, f"{shipped.name}'s rows are not the source's, in its order")
    # The table is the generator's output, not an edited copy.
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "literature_materials.csv"
        subprocess.run([sys.executable, str(repo / "silo" / "data" / "make_literature_materials.py"),
                        "--source", str(source), "--out", str(out)], check=True,
                       stdout=subprocess.DEVNULL)
        check(out.read_bytes() == shipped.read_bytes(),
              f"{shipped.name} differs from what make_literature_materials.py writes from {source}")
    print(f"rows compared with {source}: {len(src_rows)} there, {len(rows)} shipped")

if failures:
    sys.exit(f"{len(failures)} check(s) failed")
print("ok")
