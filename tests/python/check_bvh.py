#!/usr/bin/env python3
"""Independent check of a BVH export: bvhio (PyPI) reads the file and does
the forward kinematics, which must reproduce every measured joint of the
joints CSV of the same take within TOLERANCE_MM (BVH segment lengths are
fixed, so only their variation may differ). Also prints how much of the
difference the segments' length changes along each chain explain, and
(not judged) the worst and mean difference over every joint the CSV holds
while tracking, the ones placed without a measurement included.

Usage: check_bvh.py TAKE.bvh JOINTS.csv [TOLERANCE_MM (20)]
The BVH covers the CSV rows from the first one with all 13 joints measured.
BVH axes are Y up, centimetres: BVH (x, y, z) = world (x, z, -y).
"""
import csv
import sys

import bvhio

NAMES = [
    "head", "chest", "hip",
    "left_shoulder", "left_elbow", "left_hand",
    "right_shoulder", "right_elbow", "right_hand",
    "left_knee", "left_foot", "right_knee", "right_foot",
]
PARENT = {
    "chest": "hip", "head": "chest",
    "left_shoulder": "chest", "left_elbow": "left_shoulder", "left_hand": "left_elbow",
    "right_shoulder": "chest", "right_elbow": "right_shoulder", "right_hand": "right_elbow",
    "left_knee": "hip", "left_foot": "left_knee", "right_knee": "hip", "right_foot": "right_knee",
}


def dist(a, b):
    return sum((x - y) ** 2 for x, y in zip(a, b)) ** 0.5


def world_mm(p):
    return (p.x * 10.0, -p.z * 10.0, p.y * 10.0)


def main():
    bvh_path, csv_path = sys.argv[1], sys.argv[2]
    tolerance = float(sys.argv[3]) if len(sys.argv) > 3 else 20.0
    rows = []
    # Every joint the CSV places while tracking (measured or not).
    placed_rows = []
    with open(csv_path, newline="") as f:
        for row in csv.DictReader(f):
            measured = row["measured"]
            pos, placed = {}, {}
            for n, name in enumerate(NAMES):
                if row[f"{name}_x"] == "":
                    continue
                p = tuple(float(row[f"{name}_{a}"]) for a in "xyz")
                if measured[n] == "1":
                    pos[name] = p
                if measured[n] == "1" or row["state"] == "tracking":
                    placed[name] = p
            rows.append(pos)
            placed_rows.append(placed)
    first = next(i for i, r in enumerate(rows) if len(r) == 13)
    rows = rows[first:]
    placed_rows = placed_rows[first:]
    root = bvhio.readAsHierarchy(bvh_path)
    joints = {j.Name: j for j, _, _ in root.layout()}
    missing = [n for n in NAMES if n not in joints]
    if missing:
        print(f"{bvh_path}: joints missing: {missing}")
        return 1
    frames = len(root.Keyframes)
    if frames != len(rows):
        print(f"{bvh_path}: {frames} frames, but the CSV has {len(rows)} from row {first}")
        return 1
    root.loadRestPose(recursive=True)
    rest = {n: world_mm(joints[n].PositionWorld) for n in NAMES}
    rest_len = {c: dist(rest[c], rest[p]) for c, p in PARENT.items()}
    worst_plain = (0.0, None, None)
    worst_excess = (-1e9, None, None)
    compared = 0
    placed_worst, placed_sum, placed_n = (0.0, None, None), 0.0, 0
    for k in range(frames):
        root.loadPose(k, recursive=True)
        pos = rows[k]
        for name, p in placed_rows[k].items():
            err = dist(world_mm(joints[name].PositionWorld), p)
            placed_sum += err
            placed_n += 1
            if err > placed_worst[0]:
                placed_worst = (err, k, name)
        for name in NAMES:
            chain, j = [], name
            while j in PARENT:
                chain.append(j)
                j = PARENT[j]
            if name not in pos:
                continue
            err = dist(world_mm(joints[name].PositionWorld), pos[name])
            compared += 1
            if err > worst_plain[0]:
                worst_plain = (err, k, name)
            if all(c in pos and PARENT[c] in pos for c in chain):
                bound = sum(abs(dist(pos[c], pos[PARENT[c]]) - rest_len[c]) for c in chain)
                if err - bound > worst_excess[0]:
                    worst_excess = (err - bound, k, name)
    print(
        f"{frames} frames, {compared} measured joints compared: worst difference "
        f"{worst_plain[0]:.1f} mm ({worst_plain[2]} at frame {worst_plain[1]}); the marker-to-marker "
        f"length changes explain all but {max(worst_excess[0], 0.0):.1f} mm; with the joints "
        f"placed while tracking ({placed_n}): worst {placed_worst[0]:.1f} mm ({placed_worst[2]} at "
        f"frame {placed_worst[1]}), mean {placed_sum / max(placed_n, 1):.2f} mm"
    )
    if compared == 0 or worst_plain[0] > tolerance:
        print(f"FAIL: above {tolerance} mm")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
