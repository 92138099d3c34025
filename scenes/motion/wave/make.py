#!/usr/bin/env python3
"""Writes the deforming mesh of scenes/motion/wave.toml: a sheet rippling in a travelling wave, one OBJ per frame
(wave.0001.obj to wave.0024.obj), every file with the same vertices in the same order and the same faces, as a mesh
sequence needs (Python 3, standard library only; the output is deterministic, so re-running it changes no file).

The sheet is a COLS x ROWS grid of quads (two triangles each) spanning x in [-2, 2], z in [-1.5, 1.5] at rest,
displaced along y by two travelling waves whose phases advance by one period over the 24 frames, so frame 25 would
be frame 1 again and the sequence loops. Each vertex carries its exact normal (`vn`), so the sheet shades smooth.

    python3 scenes/motion/wave/make.py        # from the repository root; writes next to this script
"""

import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))

COLS, ROWS = 24, 16
FRAMES = 24
WIDTH, DEPTH = 4.0, 3.0
AMPLITUDE = 0.18


def fmt(x):
    s = f"{x:.5f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def height(x, z, phase):
    """The sheet's height and its partial derivatives at (x, z)."""
    k1, k2 = 2 * math.pi / 2.0, 2 * math.pi / 3.1
    a1 = k1 * x - phase
    a2 = k2 * (0.6 * x + 0.8 * z) - 2 * phase
    y = AMPLITUDE * (math.sin(a1) + 0.5 * math.sin(a2))
    dx = AMPLITUDE * (k1 * math.cos(a1) + 0.5 * k2 * 0.6 * math.cos(a2))
    dz = AMPLITUDE * (0.5 * k2 * 0.8 * math.cos(a2))
    return y, dx, dz


def write_frame(frame):
    phase = 2 * math.pi * (frame - 1) / FRAMES
    lines = [f"# wave frame {frame} of {FRAMES}: scenes/motion/wave/make.py", "o wave"]
    for j in range(ROWS + 1):
        for i in range(COLS + 1):
            x = -WIDTH / 2 + WIDTH * i / COLS
            z = -DEPTH / 2 + DEPTH * j / ROWS
            y, dx, dz = height(x, z, phase)
            lines.append(f"v {fmt(x)} {fmt(y)} {fmt(z)}")
            n = (-dx, 1.0, -dz)
            length = math.sqrt(sum(c * c for c in n))
            lines.append("vn " + " ".join(fmt(c / length) for c in n))
    for j in range(ROWS):
        for i in range(COLS):
            a = j * (COLS + 1) + i + 1
            b, c, d = a + 1, a + COLS + 2, a + COLS + 1
            # Counter-clockwise seen from +y: the sheet's front faces up.
            lines.append(f"f {a}//{a} {d}//{d} {c}//{c}")
            lines.append(f"f {a}//{a} {c}//{c} {b}//{b}")
    path = os.path.join(HERE, f"wave.{frame:04d}.obj")
    with open(path, "w", newline="\n") as f:
        f.write("\n".join(lines) + "\n")


def main():
    for frame in range(1, FRAMES + 1):
        write_frame(frame)


if __name__ == "__main__":
    main()
