"""The BVH export imported by Blender's own importer (io_anim_bvh, the one
File > Import > Motion Capture (.bvh) runs), headless, and its armature's
joints held against (a) the BVH's own forward kinematics, computed here
from the file's text by a small parser independent of Blender and of the
Rust code, and (b) the joints CSV `beholder replay --joints` wrote for the
same take.

Runs inside Blender's Python:

    blender --background --factory-startup --python-exit-code 1 \
        --python check_blender_bvh.py -- TAKE.bvh JOINTS.csv \
        [--fk-tolerance-mm 0.5] [--per-frame FRAMES.csv] [--rotation NATIVE]

The import settings a user should choose (IMPORT below): our BVH is in
centimetres, Y up, BVH (x, y, z) = world (x, z, -y) (docs/design.md,
crates/export/README.md). Blender's importer maps the file's -Z to its
forward axis (+Y) and the file's Y to its up axis (+Z): Blender (X, Y, Z) =
BVH (x, -z, y), which is our world frame exactly, so Forward -Z and Up Y
(the importer's defaults) are right, and Scale 0.01 turns centimetres into
Blender's metres. Update Scene FPS sets the scene to the take's 60 Hz, so
BVH frame k is Blender frame 1 + k and plays in real time (Scale FPS is
then moot and stays off); Update Scene Duration extends the timeline to
the whole take.

Compared: the 13 BVH joints named as the 13 markers (hip, chest, head,
shoulders, elbows, hands, knees, feet; crates/body's NODES anchored at a
marker), each pose bone's head in world space at every frame. The joints
CSV covers more rows than the BVH: the BVH starts at its first row with all
13 joints measured, and only a joint measured in its row is compared (as
check_bvh.py does).

Prints a per-joint table (max and mean distance, mm) for (a) and (b), the
worst frames, and one last line

    RESULT frames=N fk_max_mm=.. fk_mean_mm=.. csv_max_mm=.. csv_mean_mm=..

for the system test (tests/tests/blender.rs) to read. Exits 1 when (a)'s
worst distance is above --fk-tolerance-mm (0.5 mm).
"""
import csv
import math
import sys

import bpy

NAMES = [
    "head", "chest", "hip",
    "left_shoulder", "left_elbow", "left_hand",
    "right_shoulder", "right_elbow", "right_hand",
    "left_knee", "left_foot", "right_knee", "right_foot",
]

# What the user sets in File > Import > Motion Capture (.bvh).
IMPORT = dict(
    target="ARMATURE",
    global_scale=0.01,  # Transform > Scale: centimetres to metres
    axis_forward="-Z",  # Transform > Forward
    axis_up="Y",  # Transform > Up
    rotate_mode="NATIVE",  # Transform > Rotation: Euler (Native), the file's ZXY
    frame_start=1,  # Animation > Start Frame
    update_scene_fps=True,  # Animation > Update Scene FPS
    update_scene_duration=True,  # Animation > Update Scene Duration
    use_fps_scale=False,  # Animation > Scale FPS
    use_cyclic=False,  # Animation > Loop
)


# --- an independent BVH reader and forward kinematics (plain Python) -----


def mat_mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def mat_vec(a, v):
    return [sum(a[i][k] * v[k] for k in range(3)) for i in range(3)]


def axis_rotation(axis, degrees):
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    if axis == "X":
        return [[1, 0, 0], [0, c, -s], [0, s, c]]
    if axis == "Y":
        return [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    return [[c, -s, 0], [s, c, 0], [0, 0, 1]]


def read_bvh(path):
    """Joints (name, parent index, offset, channels) in file order, frame
    time and the motion rows."""
    with open(path) as f:
        words = f.read().split()
    assert words[0] == "HIERARCHY", "not a BVH file"
    joints, stack, i = [], [], 1
    while words[i] != "MOTION":
        w = words[i]
        if w in ("ROOT", "JOINT"):
            joints.append({"name": words[i + 1], "parent": stack[-1] if stack else None})
            i += 2
        elif w == "End":  # End Site { OFFSET x y z }: no channels, not a joint
            i = words.index("}", i) + 1
        elif w == "{":
            stack.append(len(joints) - 1)
            i += 1
        elif w == "}":
            stack.pop()
            i += 1
        elif w == "OFFSET":
            joints[-1]["offset"] = [float(x) for x in words[i + 1:i + 4]]
            i += 4
        elif w == "CHANNELS":
            n = int(words[i + 1])
            joints[-1]["channels"] = words[i + 2:i + 2 + n]
            i += 2 + n
        else:
            raise ValueError(f"unexpected {w!r} in the hierarchy")
    assert words[i + 1] == "Frames:" and words[i + 3] == "Frame" and words[i + 4] == "Time:"
    frames, frame_time = int(words[i + 2]), float(words[i + 5])
    values = [float(x) for x in words[i + 6:]]
    width = sum(len(j["channels"]) for j in joints)
    assert len(values) == frames * width, f"{len(values)} values, want {frames} x {width}"
    rows = [values[k * width:(k + 1) * width] for k in range(frames)]
    return joints, frame_time, rows


def forward_kinematics(joints, row):
    """Every joint's position (BVH axes and units) in one frame: a joint's
    rotation is the product of its rotation channels in the order listed,
    its place its parent's plus the parent's rotation times its offset; the
    root's position channels place it (its OFFSET, zero in ours, added)."""
    at, rot, c = [], [], 0
    for j in joints:
        r = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
        pos = [0.0, 0.0, 0.0]
        for ch in j["channels"]:
            v = row[c]
            c += 1
            if ch.endswith("rotation"):
                r = mat_mul(r, axis_rotation(ch[0], v))
            else:
                pos["XYZ".index(ch[0])] = v
        p = j["parent"]
        if p is None:
            at.append([o + q for o, q in zip(j["offset"], pos)])
            rot.append(r)
        else:
            off = mat_vec(rot[p], j["offset"])
            at.append([a + o for a, o in zip(at[p], off)])
            rot.append(mat_mul(rot[p], r))
    return at


def bvh_cm_to_world_mm(p):
    """BVH (x, y, z) cm = world (x, z, -y): world = (x, -z, y) x 10 mm."""
    return (p[0] * 10.0, -p[2] * 10.0, p[1] * 10.0)


def read_joints_csv(path):
    """Per row: the measured joints' positions (mm)."""
    rows = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            measured = row["measured"]
            rows.append({
                name: tuple(float(row[f"{name}_{a}"]) for a in "xyz")
                for n, name in enumerate(NAMES) if measured[n] == "1"
            })
    return rows


# --- statistics ----------------------------------------------------------


class Stats:
    def __init__(self):
        self.max = {n: 0.0 for n in NAMES}
        self.sum = {n: 0.0 for n in NAMES}
        self.count = {n: 0 for n in NAMES}
        self.worst = (0.0, None, None)

    def add(self, frame, name, d):
        self.sum[name] += d
        self.count[name] += 1
        if d > self.max[name]:
            self.max[name] = d
        if d > self.worst[0]:
            self.worst = (d, frame, name)

    def overall(self):
        n = sum(self.count.values())
        return max(self.max.values()), (sum(self.sum.values()) / n if n else float("nan")), n

    def mean(self, name):
        return self.sum[name] / self.count[name] if self.count[name] else float("nan")


def dist(a, b):
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


def work_around_python_311():
    """Blender's importer opens the file with mode 'rU', which Python 3.11
    removed ("ValueError: invalid mode: 'rU'"): blender.org's builds of
    Blender 3.x bundle a Python where 'U' is still accepted, but Debian 12's
    Blender 3.4.1 runs on Debian's Python 3.11 and cannot import any BVH.
    There, the importer's module gets an `open` that drops the 'U' (what
    Python 3 does anyway: universal newlines are the default); the rest of
    the importer runs as Blender ships it. Returns whether it was needed."""
    import builtins
    import os

    try:
        builtins.open(os.devnull, "rU").close()
        return False
    except ValueError:
        pass
    from io_anim_bvh import import_bvh

    def open_without_u(file, mode="r", *args, **kwargs):
        return builtins.open(file, mode.replace("U", ""), *args, **kwargs)

    import_bvh.open = open_without_u
    return True


def parse_args(argv):
    args = {"fk_tolerance": 0.5, "per_frame": None, "rotation": IMPORT["rotate_mode"]}
    pos, i = [], 0
    while i < len(argv):
        if argv[i] == "--fk-tolerance-mm":
            args["fk_tolerance"] = float(argv[i + 1])
            i += 2
        elif argv[i] == "--per-frame":
            args["per_frame"] = argv[i + 1]
            i += 2
        elif argv[i] == "--rotation":
            args["rotation"] = argv[i + 1]
            i += 2
        else:
            pos.append(argv[i])
            i += 1
    if len(pos) != 2:
        raise SystemExit("usage: blender ... --python check_blender_bvh.py -- TAKE.bvh JOINTS.csv "
                         "[--fk-tolerance-mm MM] [--per-frame OUT.csv] [--rotation MODE]")
    args["bvh"], args["csv"] = pos
    return args


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    args = parse_args(argv)
    joints, frame_time, motion = read_bvh(args["bvh"])
    index = {j["name"]: k for k, j in enumerate(joints)}
    missing = [n for n in NAMES if n not in index]
    if missing:
        print(f"FAIL: the BVH has no joints {missing}")
        return 1
    csv_rows = read_joints_csv(args["csv"])
    first = next((k for k, r in enumerate(csv_rows) if len(r) == 13), None)
    if first is None or len(csv_rows) - first != len(motion):
        print(f"FAIL: {len(motion)} BVH frames, the CSV has {len(csv_rows)} rows, "
              f"all 13 measured first in row {first}")
        return 1
    csv_rows = csv_rows[first:]

    # Blender's own importer, as File > Import > Motion Capture (.bvh).
    scene = bpy.context.scene
    for obj in list(scene.objects):  # the factory scene's cube, camera and light
        bpy.data.objects.remove(obj)
    if work_around_python_311():
        print(f"note: Blender {bpy.app.version_string} on Python {sys.version.split()[0]}: its BVH "
              "importer's open(path, 'rU') fails on Python 3.11 (Debian 12's Blender cannot "
              "import a BVH from the menu); imported with the 'U' dropped")
    settings = dict(IMPORT, rotate_mode=args["rotation"])
    result = bpy.ops.import_anim.bvh(filepath=args["bvh"], **settings)
    if result != {"FINISHED"}:
        print(f"FAIL: the import returned {result}")
        return 1
    arm = bpy.context.view_layer.objects.active
    if arm is None or arm.type != "ARMATURE":
        print("FAIL: no armature imported")
        return 1
    units = scene.unit_settings
    fps = scene.render.fps / scene.render.fps_base
    print(f"imported {arm.name!r}: {len(arm.pose.bones)} bones, scene {fps:.3f} fps "
          f"(BVH {1.0 / frame_time:.3f}), frames {scene.frame_start}..{scene.frame_end}, "
          f"units {units.system} x {units.scale_length}, settings {settings}")
    problems = []
    if abs(fps - 1.0 / frame_time) > 1e-3:
        problems.append(f"scene at {fps} fps, the BVH at {1.0 / frame_time}")
    if scene.frame_end < IMPORT["frame_start"] + len(motion) - 1:
        problems.append(f"the scene ends at frame {scene.frame_end}, before the take")
    if units.system != "METRIC" or units.scale_length != 1.0:
        problems.append("the scene's unit is not the metre")

    fk, vs_csv = Stats(), Stats()
    per_frame = []
    for k, row in enumerate(motion):
        scene.frame_set(IMPORT["frame_start"] + k)
        ours = forward_kinematics(joints, row)
        f_fk, f_csv = [], []
        for name in NAMES:
            head = arm.matrix_world @ arm.pose.bones[name].head  # metres, world
            blender_mm = tuple(1000.0 * c for c in head)
            d = dist(blender_mm, bvh_cm_to_world_mm(ours[index[name]]))
            fk.add(k, name, d)
            f_fk.append(d)
            if name in csv_rows[k]:
                d = dist(blender_mm, csv_rows[k][name])
                vs_csv.add(k, name, d)
                f_csv.append(d)
        per_frame.append((k, max(f_fk), sum(f_fk) / len(f_fk),
                          max(f_csv) if f_csv else float("nan"),
                          sum(f_csv) / len(f_csv) if f_csv else float("nan"), len(f_csv)))

    if args["per_frame"]:
        with open(args["per_frame"], "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["bvh_frame", "blender_frame", "fk_max_mm", "fk_mean_mm",
                        "csv_max_mm", "csv_mean_mm", "csv_joints"])
            for k, a, b, c, d, n in per_frame:
                w.writerow([k, IMPORT["frame_start"] + k, f"{a:.5f}", f"{b:.5f}",
                            f"{c:.4f}", f"{d:.4f}", n])

    print(f"{'joint':<16}{'(a) FK max':>12}{'mean':>10}{'(b) CSV max':>13}{'mean':>10}{'n':>6}  mm")
    for name in NAMES:
        print(f"{name:<16}{fk.max[name]:>12.5f}{fk.mean(name):>10.5f}"
              f"{vs_csv.max[name]:>13.3f}{vs_csv.mean(name):>10.3f}{vs_csv.count[name]:>6}")
    worst = sorted(per_frame, key=lambda r: -r[3] if r[5] else 0.0)[:5]
    print("worst frames against the CSV (BVH frame: max, mean mm): "
          + ", ".join(f"{k}: {c:.2f}, {d:.2f}" for k, _, _, c, d, _ in worst))
    fk_max, fk_mean, _ = fk.overall()
    csv_max, csv_mean, csv_n = vs_csv.overall()
    print(f"(a) Blender against the BVH's own FK: max {fk_max:.5f} mm "
          f"({fk.worst[2]} at BVH frame {fk.worst[1]}), mean {fk_mean:.5f} mm, "
          f"{len(motion)} frames x 13 joints")
    print(f"(b) Blender against the joints CSV: max {csv_max:.3f} mm "
          f"({vs_csv.worst[2]} at BVH frame {vs_csv.worst[1]}), mean {csv_mean:.3f} mm, "
          f"{csv_n} measured joints")
    if fk_max > args["fk_tolerance"]:
        problems.append(f"(a) {fk_max:.5f} mm above {args['fk_tolerance']} mm")
    print(f"RESULT frames={len(motion)} fk_max_mm={fk_max:.6f} fk_mean_mm={fk_mean:.6f} "
          f"csv_max_mm={csv_max:.4f} csv_mean_mm={csv_mean:.4f} csv_joints={csv_n}")
    if problems:
        print("FAIL: " + "; ".join(problems))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
