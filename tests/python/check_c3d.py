#!/usr/bin/env python3
"""Independent check of a C3D export with ezc3d (PyPI): labels, rate, units
and every value against the joints CSV of the same take (measured joints
within TOLERANCE_MM; unmeasured samples invalid, residual < 0).

Usage: check_c3d.py TAKE.c3d JOINTS.csv RATE_HZ
"""
import csv
import sys

import ezc3d
import numpy as np

NAMES = [
    "head", "chest", "hip",
    "left_shoulder", "left_elbow", "left_hand",
    "right_shoulder", "right_elbow", "right_hand",
    "left_knee", "left_foot", "right_knee", "right_foot",
]
# The C3D stores 32-bit floats: measured within 0.00017 mm of the CSV on
# every take of tests/tests/exports.rs; held at 2x.
TOLERANCE_MM = 0.00035


def main():
    c3d_path, csv_path, rate = sys.argv[1], sys.argv[2], float(sys.argv[3])
    c = ezc3d.c3d(c3d_path)
    problems = []
    labels = [s.strip() for s in c["parameters"]["POINT"]["LABELS"]["value"]]
    if labels != NAMES:
        problems.append(f"labels {labels}")
    units = c["parameters"]["POINT"]["UNITS"]["value"][0].strip()
    if units != "mm":
        problems.append(f"units {units!r}")
    got_rate = c["parameters"]["POINT"]["RATE"]["value"][0]
    if abs(got_rate - rate) > 1e-3:
        problems.append(f"rate {got_rate} Hz, want {rate}")
    points = c["data"]["points"]  # 4 x 13 x frames; invalid samples are NaN
    residuals = c["data"]["meta_points"]["residuals"]  # 1 x 13 x frames
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    if points.shape[2] != len(rows):
        problems.append(f"{points.shape[2]} frames, the CSV has {len(rows)}")
        rows = rows[: points.shape[2]]
    worst, valid, invalid = 0.0, 0, 0
    for k, row in enumerate(rows):
        for n, name in enumerate(NAMES):
            if row["measured"][n] == "1":
                want = np.array([float(row[f"{name}_{a}"]) for a in "xyz"])
                got = points[:3, n, k]
                err = float(np.max(np.abs(got - want)))
                worst = max(worst, err)
                valid += 1
                if not err <= TOLERANCE_MM or residuals[0, n, k] < 0:
                    problems.append(f"frame {k} {name}: {got} vs {want}, residual {residuals[0, n, k]}")
            else:
                invalid += 1
                if residuals[0, n, k] >= 0 or not np.all(np.isnan(points[:3, n, k])):
                    problems.append(f"frame {k} {name}: unmeasured but valid ({points[:3, n, k]}, residual {residuals[0, n, k]})")
            if len(problems) > 3:
                break
    if problems:
        print("FAIL: " + "; ".join(problems[:4]))
        return 1
    print(f"{points.shape[2]} frames at {got_rate:g} Hz: {valid} measured samples within {worst:.5f} mm, {invalid} invalid")
    return 0


if __name__ == "__main__":
    sys.exit(main())
