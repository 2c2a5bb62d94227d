#!/usr/bin/env python3
"""Writes the seed corpus of fuzz_search.c into tests/stress/corpus/ (small
files; see the input format in fuzz_search.c). Run again to regenerate."""
import math
import os
import random
import struct

here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")
os.makedirs(here, exist_ok=True)


def header(mode, what=0, threads2=False, padded=False, raw_r=None, m=0, e=128, off=0, unit_exp=4,
           flags=0):
    b0 = mode | (what << 2) | (0x20 if threads2 else 0) | (0x40 if padded else 0)
    if raw_r is not None:
        b0 |= 0x80
        r = struct.pack("<d", raw_r)
    else:
        r = bytes([m, e]) + bytes(6)
    return bytes([b0]) + r + bytes([off, unit_exp, flags])


def lattice_body(points):
    return b"".join(struct.pack("<3h", *p) for p in points)


def raw64(points):
    return b"".join(struct.pack("<3d", *p) for p in points)


def raw32(points):
    return b"".join(struct.pack("<3f", *p) for p in points)


def write(name, data):
    with open(os.path.join(here, name), "wb") as f:
        f.write(data)


rng = random.Random(6)
cube = [(i, j, k) for i in range(5) for j in range(5) for k in range(5)]
# lattice of unit 2^-4 with r = 2^-4 (m 0, e 124): ties along axes
write("lattice_ties", header(1, unit_exp=4, m=0, e=124) + lattice_body(cube))
for off in range(8):
    write("lattice_offset_%d" % off, header(1, off=off, unit_exp=4, m=8, e=124, threads2=off % 2 == 1)
          + lattice_body(cube))
write("lattice_diagonals", header(1, unit_exp=0, m=0, e=130) +  # r = 4 ... (3,4,0) at 5: e=130 -> 4
      lattice_body([(0, 0, 0), (3, 4, 0), (1, 2, 2), (2, 3, 6), (1, 4, 8), (4, 4, 7), (0, 0, 5)]))
write("lattice_dense", header(1, unit_exp=10, m=15, e=125) +
      lattice_body([(rng.randrange(-20, 20), rng.randrange(-20, 20), rng.randrange(-20, 20)) for _ in range(300)]))
write("lattice_line", header(1, unit_exp=3, m=0, e=125, what=3) + lattice_body([(i, 0, 0) for i in range(200)]))
write("lattice_f32", header(3, unit_exp=6, m=4, e=123, padded=True) + lattice_body(cube))
write("raw64_uniform", header(0, raw_r=0.15) +
      raw64([(rng.random(), rng.random(), rng.random()) for _ in range(150)]))
write("raw64_far", header(0, raw_r=1e-3, threads2=True) +
      raw64([(1e12 + rng.random() * 1e-2, rng.random() * 1e-2, -1e12) for _ in range(100)]))
write("raw64_nan", header(0, raw_r=0.2) + raw64([(0, 0, 0), (0.1, 0.1, 0.1), (float("nan"), 0, 0)]))
write("raw64_inf", header(0, raw_r=0.2) + raw64([(0, 0, 0), (0.1, float("inf"), 0.1)]))
write("raw64_bad_radius_neg", header(0, raw_r=-1.0) + raw64([(0, 0, 0), (0.1, 0, 0)]))
write("raw64_bad_radius_nan", header(0, raw_r=float("nan")) + raw64([(0, 0, 0)]))
write("raw64_bad_radius_zero", header(0, raw_r=0.0) + raw64([(0, 0, 0)]))
write("raw64_huge_radius", header(0, raw_r=1e300) + raw64([(1e300, 0, 0), (-1e300, 0, 0), (0, 0, 0)]))
write("raw64_coincident", header(0, raw_r=1e-30, what=7) + raw64([(0.5, 0.5, 0.5)] * 20 + [(0.5, 0.5, math.nextafter(0.5, 1))]))
write("raw64_subnormal", header(0, raw_r=1e-150) + raw64([(k * 5e-324, 0, 1e-151 * k) for k in range(40)]))
write("raw32_uniform", header(2, raw_r=0.2, padded=True) +
      raw32([(rng.random(), rng.random(), rng.random()) for _ in range(120)]))
# byte 11: a skin context, points moved 0.999 (flags 0x0a) and 1.5 (0x0e) of
# what the kept candidates allow, skins 0.1 and 0.4
write("skin_lattice_at_bound", header(1, unit_exp=4, m=0, e=124, flags=0x0a) + lattice_body(cube))
write("skin_raw64_past_bound", header(0, raw_r=0.15, threads2=True, flags=0x3e) +
      raw64([(rng.random(), rng.random(), rng.random()) for _ in range(150)]))
write("skin_raw32_any_order", header(2, raw_r=0.2, flags=0x1b) +
      raw32([(rng.random(), rng.random(), rng.random()) for _ in range(120)]))
write("empty", header(0, raw_r=1.0))
write("one_point", header(1, m=0, e=128) + lattice_body([(1, 2, 3)]))
# byte 11 bits 6-7: a periodic box from the points' bounds (3: all axes, 2: x and z);
# a lattice of spacing r with points on both faces (the same place, and pairs
# exactly at r across the faces), in any order (bit 0)
write("periodic_lattice_faces", header(1, unit_exp=2, m=0, e=128, flags=0xc1) +
      lattice_body([(4 * i, 4 * j, 4 * k) for i in range(9) for j in range(9) for k in range(5)]))
write("periodic_raw64_xz", header(0, raw_r=0.15, threads2=True, flags=0x80) +
      raw64([(rng.random(), rng.random(), rng.random()) for _ in range(150)]))
print("corpus: %d files in %s" % (len(os.listdir(here)), here))
