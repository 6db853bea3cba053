#!/usr/bin/env python3
"""Writes hopper_grains.csv: grains on a jittered square lattice inside a cylinder."""
import math
import random

random.seed(3)
d, spacing, radius = 0.01, 0.0115, 0.044
rows = []
z = 0.01
gid = 0
while len(rows) < 300:
    n = int(2 * radius / spacing) + 1
    for i in range(n):
        for j in range(n):
            x = -radius + i * spacing + random.uniform(-5e-4, 5e-4)
            y = -radius + j * spacing + random.uniform(-5e-4, 5e-4)
            if math.hypot(x, y) < radius - 0.5 * d and len(rows) < 300:
                rows.append((gid, d, x, y, z, 0, 0, -0.5, 0, 0, 0))
                gid += 1
    z += spacing
with open("hopper_grains.csv", "w") as f:
    f.write("id,diameter,x,y,z,vx,vy,vz,wx,wy,wz\n")
    for r in rows:
        f.write(",".join(f"{v:.6g}" for v in r) + "\n")
