"""ezc3d's reading of C3D files, as JSON, for the differential tests against the mocap crate.

    python tests/ezc3d_dump.py dump FILE      print what ezc3d reads from FILE
    python tests/ezc3d_dump.py make DIR       write synthetic C3D files with ezc3d into DIR

`dump` prints one JSON object: labels, rate, first_frame (ezc3d's, 0-based), frames, units,
scale (POINT:SCALE), and points[f][m] = [x, y, z], or null where ezc3d marks the sample
missing (NaN: a negative residual word, or NaN coordinates in the file).

`make` writes files whose statements of their frame count disagree, as some vendors' exports
do (the header's last frame past POINT:FRAMES and the data), and a file whose data ends
early; see the `make` function.
"""

import json
import math
import struct
import sys

import ezc3d
import numpy as np


def dump(path):
    c = ezc3d.c3d(path)
    points = c["data"]["points"]  # [4, markers, frames]
    rows = []
    for f in range(points.shape[2]):
        row = []
        for m in range(points.shape[1]):
            xyz = [float(v) for v in points[:3, m, f]]
            row.append(None if any(math.isnan(v) for v in xyz) else xyz)
        rows.append(row)
    p = c["parameters"]["POINT"]
    units = p["UNITS"]["value"] if "UNITS" in p else [""]
    out = {
        "labels": [l.strip() for l in p["LABELS"]["value"]],
        "rate": float(c["header"]["points"]["frame_rate"]),
        "first_frame": int(c["header"]["points"]["first_frame"]),
        "frames": int(points.shape[2]),
        "units": units[0].strip() if units else "",
        "scale": float(p["SCALE"]["value"][0]),
        "points": rows,
    }
    json.dump(out, sys.stdout)


def write(path, frames, markers, rate):
    """A float C3D (ezc3d writes no other) with a smooth marker motion and one gap."""
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = ["m%d" % k for k in range(markers)]
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, markers, frames))
    t = np.arange(frames) / rate
    for k in range(markers):
        pts[0, k, :] = 100.0 * k + 50.0 * np.sin(t + k)
        pts[1, k, :] = 20.0 * np.cos(2 * t) - 3.0 * k
        pts[2, k, :] = 900.0 + 10.0 * t
    pts[:3, 0, 3:5] = np.nan  # a gap in the first marker
    c["data"]["points"] = pts
    c.write(path)


def patch_header_last_frame(path, last):
    with open(path, "r+b") as f:
        f.seek(8)  # word 5: the last frame (Intel byte order, as ezc3d writes)
        f.write(struct.pack("<H", last))


def make(folder):
    # Frames 1..1149 in the header, 29 in POINT:FRAMES and in the data (the NDI export's case),
    # at 5 Hz, so that the recording is long enough for a task's horizon.
    write(folder + "/header_past_frames.c3d", frames=29, markers=5, rate=5.0)
    patch_header_last_frame(folder + "/header_past_frames.c3d", 1149)
    # POINT:FRAMES and the header say 29, but the data section ends after about half of them.
    write(folder + "/truncated_data.c3d", frames=29, markers=5, rate=30.0)
    with open(folder + "/truncated_data.c3d", "r+b") as f:
        f.seek(0, 2)
        size = f.tell()
        f.truncate(size - 512 - 15 * 5 * 16)


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "dump":
        dump(sys.argv[2])
    elif len(sys.argv) == 3 and sys.argv[1] == "make":
        make(sys.argv[2])
    else:
        sys.exit(__doc__)
