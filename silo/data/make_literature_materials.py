#!/usr/bin/env python3
"""Writes silo/data/literature_materials.csv from the seed paper's table of grain materials
(../shared/data/literature_materials_source.csv beside the repository): the source's columns
and cells as they are, plus pi3 = rho g d / E at g = 9.81 m/s^2. Rerun it after the source
changes; the table it writes is not edited by hand.

usage: make_literature_materials.py [--source CSV] [--out CSV]
"""
import argparse
import csv
import math
from pathlib import Path

G = 9.81  # m/s^2: none of these studies varied gravity (source README)
HERE = Path(__file__).resolve().parent
SOURCE = HERE.parent.parent.parent / "shared" / "data" / "literature_materials_source.csv"


def pi3(row):
    """rho g d / E as text: "0" for a rigid grain (E = inf; the source leaves its density
    empty, and its README gives Pi3 = 0), "" where the density is unknown, otherwise the
    shortest text that reads back as the same double."""
    e = float(row["youngs_modulus_pa"])
    if math.isinf(e):
        return "0"
    if row["density_kg_m3"] == "":
        return ""
    return repr(float(row["density_kg_m3"]) * G * float(row["grain_diameter_m"]) / e)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--source", type=Path, default=SOURCE)
    p.add_argument("--out", type=Path, default=HERE / "literature_materials.csv")
    a = p.parse_args()
    with open(a.source, newline="") as f:
        reader = csv.DictReader(f)
        columns = list(reader.fieldnames)
        rows = list(reader)
    with open(a.out, "w", newline="") as f:
        w = csv.DictWriter(f, columns + ["pi3"], lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({**r, "pi3": pi3(r)})
    print(f"{a.out}: {len(rows)} materials from {a.source}")


if __name__ == "__main__":
    main()
