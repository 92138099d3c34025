#!/usr/bin/env python3
"""Writes the meshes of scenes/poolhall.toml that raystream's built-in shapes cannot make (Python 3, standard
library only; the output is deterministic, so re-running it changes no file):

- ball_band.obj / ball_caps.obj: a unit sphere cut at latitude +-BAND_DEG into its equatorial band and its two caps,
  so a striped ball is the band in its colour and the caps in ivory;
- ball_disc.obj / ball_body.obj: the same sphere cut into the cap within DISC_DEG of +y (the white number disc of a
  solid ball) and the rest;
- ashtray.obj: a round glass ashtray, a closed solid of revolution (so refraction enters and leaves it), 2.4 units
  across and 0.5 high, resting on y = 0.

All four ball parts share their cut rings' vertices exactly (same angles, same arithmetic), so a ball made of two
parts has no crack. Spheres carry their exact normals (`vn`) and are shaded smooth; the ashtray is smooth around its
axis and sharp at the rim and the base. Units: a pool ball's radius is 1 (the scene places and colours the parts).

    python3 scenes/poolhall/make.py        # from the repository root; writes next to this script
"""

import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))

SEGMENTS = 48  # around the axis
RING_DEG = 7.5  # latitude step of the sphere (24 rings pole to pole)
BAND_DEG = 30.0  # the stripe covers latitudes -30..30 degrees: half the ball's height, as on a real ball
DISC_DEG = 27.5  # the number disc's angular radius


def fmt(x):
    s = f"{x:.5f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def latitudes(cuts):
    """Polar angles (degrees from +y) from 0 to 180 in steps of about RING_DEG, with every cut angle included."""
    angles = {0.0, 180.0}
    angles.update(cuts)
    n = round(180.0 / RING_DEG)
    for i in range(1, n):
        a = i * 180.0 / n
        if all(abs(a - c) > RING_DEG / 3 for c in cuts):
            angles.add(a)
    return sorted(angles)


def sphere_part(thetas, lo, hi):
    """Vertices, normals and faces of the unit sphere between polar angles lo and hi (degrees), rings at `thetas`."""
    rings = [t for t in thetas if lo - 1e-9 <= t <= hi + 1e-9]
    verts, faces = [], []
    index = {}

    def vert(r, s):
        key = (r, s % SEGMENTS if rings[r] not in (0.0, 180.0) else 0)
        if key not in index:
            th = math.radians(rings[r])
            ph = 2.0 * math.pi * key[1] / SEGMENTS
            verts.append((math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph)))
            index[key] = len(verts)
        return index[key]

    for r in range(len(rings) - 1):
        for s in range(SEGMENTS):
            a, b, c, d = vert(r, s), vert(r, s + 1), vert(r + 1, s + 1), vert(r + 1, s)
            # Counter-clockwise seen from outside: y falls from ring r to r + 1, phi grows towards +z.
            if rings[r] != 0.0:
                faces.append((a, b, c))
            if rings[r + 1] != 180.0:
                faces.append((a, c, d))
    return verts, verts, faces


def ashtray():
    """A lathed glass ashtray: profile (radius, height) points around the closed outline, sharp where marked."""
    # Outer wall from the base up to the rim, across the rim, down the inner bowl to the axis, and the base back
    # out. (r, y, sharp).
    profile = [
        (0.0, 0.0, True),
        (1.0, 0.0, True),
        (1.12, 0.06, False),
        (1.18, 0.2, False),
        (1.2, 0.36, False),
        (1.18, 0.46, False),
        (1.12, 0.5, True),
        (0.98, 0.5, True),
        (0.93, 0.44, False),
        (0.86, 0.33, False),
        (0.72, 0.24, False),
        (0.5, 0.19, False),
        (0.25, 0.17, False),
        (0.0, 0.165, True),
    ]
    n = len(profile)
    seg = 96
    verts, normals, faces = [], [], []

    def edge_normal(e):
        """Outward normal in the (r, y) plane of profile edge e -> e + 1. The outline runs counter-clockwise
        (out along the base, up the outer wall, in across the rim, down the bowl), so outward is (dy, -dr)."""
        (r0, y0, _), (r1, y1, _) = profile[e], profile[e + 1]
        length = math.hypot(r1 - r0, y1 - y0)
        return ((y1 - y0) / length, -(r1 - r0) / length)

    def vertex_normal(e, k):
        """The normal at profile point k as an end of edge e: the edge's own at a sharp point, else the mean of
        the two edges meeting there."""
        if profile[k][2]:
            return edge_normal(e)
        (ar, ay), (br, by) = edge_normal(k - 1), edge_normal(k)
        length = math.hypot(ar + br, ay + by)
        return ((ar + br) / length, (ay + by) / length)

    # Each profile edge gets its own two rings of vertices, so sharp points (rim, base) stay crisp.
    for e in range(n - 1):
        ring = []
        for k in (e, e + 1):
            r, y, _ = profile[k]
            nr, ny = vertex_normal(e, k)
            row = []
            for s in range(seg):
                if r == 0.0 and s > 0:
                    row.append(row[0])
                    continue
                ph = 2.0 * math.pi * s / seg
                c, si = math.cos(ph), math.sin(ph)
                verts.append((r * c, y, r * si))
                normals.append((nr * c, ny, nr * si))
                row.append(len(verts))
            ring.append(row)
        for s in range(seg):
            a, b = ring[0][s], ring[0][(s + 1) % seg]
            c, d = ring[1][(s + 1) % seg], ring[1][s]
            # With phi turning towards +z, (a, d, c) and (a, c, b) face along d/dt x d/dphi, which is outward.
            for tri in ((a, d, c), (a, c, b)):
                if len(set(tri)) == 3:
                    faces.append(tri)
    return verts, normals, faces


def write_obj(name, header, verts, normals, faces):
    lines = [f"# {header}", "# Generated by scenes/poolhall/make.py; do not edit by hand."]
    lines += [f"v {fmt(x)} {fmt(y)} {fmt(z)}" for x, y, z in verts]
    lines += [f"vn {fmt(x)} {fmt(y)} {fmt(z)}" for x, y, z in normals]
    lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in faces]
    with open(os.path.join(HERE, name), "w", newline="\n") as f:
        f.write("\n".join(lines) + "\n")
    print(f"wrote {name}: {len(faces)} triangles")


def main():
    band = latitudes([90.0 - BAND_DEG, 90.0 + BAND_DEG])
    lo, hi = 90.0 - BAND_DEG, 90.0 + BAND_DEG
    write_obj("ball_band.obj", f"Unit sphere, latitudes -{BAND_DEG}..{BAND_DEG} deg (a striped ball's stripe)",
              *sphere_part(band, lo, hi))
    v1, n1, f1 = sphere_part(band, 0.0, lo)
    v2, n2, f2 = sphere_part(band, hi, 180.0)
    off = len(v1)
    write_obj("ball_caps.obj", "Unit sphere, the two caps outside the stripe", v1 + v2, n1 + n2,
              f1 + [(a + off, b + off, c + off) for a, b, c in f2])
    disc = latitudes([DISC_DEG])
    write_obj("ball_disc.obj", f"Unit sphere, the cap within {DISC_DEG} deg of +y (a ball's number disc)",
              *sphere_part(disc, 0.0, DISC_DEG))
    write_obj("ball_body.obj", "Unit sphere without the number disc", *sphere_part(disc, DISC_DEG, 180.0))
    write_obj("ashtray.obj", "Glass ashtray, a closed solid of revolution, 2.4 across, 0.5 high, on y = 0",
              *ashtray())


if __name__ == "__main__":
    main()
