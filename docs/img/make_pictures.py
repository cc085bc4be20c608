#!/usr/bin/env python3
"""Draws the user's guide's pictures as SVG (Python 3 standard library only).

    python3 docs/img/make_pictures.py        # writes the SVGs beside this script

markers_front.svg, markers_back.svg: the 13 markers on the virtual actor in
its T-pose (front and side view; back view), from the body measures of
crates/sim/src/body.rs (`mod dims`, `BodyPose::tpose`, `BodyPose::markers`).

studio_ring6.svg, studio_ring8.svg: top views of the built-in rigs
`builtin:ring6` and `builtin:ring8` (crates/geometry/src/rig.rs,
`ring_rig`), with the floor area where three or more cameras see a marker
at the feet markers' height and at the head marker's height (each camera's
lens and image size from the same function; the actor's own body and the
LEDs' beam are not taken into account).

Every number below is copied from those files; the comments say where.
"""

import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))

# ---------------------------------------------------------------------------
# The actor (crates/sim/src/body.rs, `mod dims`: a 1.75 m adult, metres).
PELVIS_H = 0.93
HIP_HALF_WIDTH = 0.09
THIGH = 0.43
SHIN = 0.42
SHOULDER_UP = 0.50
SHOULDER_HALF_WIDTH = 0.19
UPPER_ARM = 0.29
FOREARM = 0.27
CHEST_UP = 0.33
CHEST_FORWARD = 0.12
HIP_FORWARD = 0.11
HEAD_UP = 0.81
KNEE_FORWARD = 0.05
FOOT_FORWARD = 0.05
SHOULDER_TOP = 0.04
HEAD_FORWARD = 0.02  # BodyPose::markers: local[0] = on_torso(0.02, 0.0, HEAD_UP)
# BodyPose::tpose: each leg 4 degrees out to the side, arms horizontal.
LEG_ABDUCTION_DEG = 4.0

JOINTS = [
    "head", "chest", "hip",
    "left_shoulder", "left_elbow", "left_hand",
    "right_shoulder", "right_elbow", "right_hand",
    "left_knee", "left_foot", "right_knee", "right_foot",
]  # docs/design.md's order


def tpose():
    """The 13 markers and the joint centres of the T-pose in the actor's
    frame (x forward, y to the actor's left, z up), metres."""
    a = math.radians(LEG_ABDUCTION_DEG)
    m = {
        "head": (HEAD_FORWARD, 0.0, PELVIS_H + HEAD_UP),
        "chest": (CHEST_FORWARD, 0.0, PELVIS_H + CHEST_UP),
        "hip": (HIP_FORWARD, 0.0, PELVIS_H),
    }
    centres = {}
    for side, s in (("left", 1.0), ("right", -1.0)):
        shoulder = (0.0, s * SHOULDER_HALF_WIDTH, PELVIS_H + SHOULDER_UP)
        elbow = (0.0, s * (SHOULDER_HALF_WIDTH + UPPER_ARM), shoulder[2])
        wrist = (0.0, s * (SHOULDER_HALF_WIDTH + UPPER_ARM + FOREARM), shoulder[2])
        hip_joint = (0.0, s * HIP_HALF_WIDTH, PELVIS_H)
        knee = (0.0, s * (HIP_HALF_WIDTH + THIGH * math.sin(a)), PELVIS_H - THIGH * math.cos(a))
        ankle = (0.0, s * (HIP_HALF_WIDTH + (THIGH + SHIN) * math.sin(a)),
                 PELVIS_H - (THIGH + SHIN) * math.cos(a))
        m[side + "_shoulder"] = (0.0, shoulder[1], shoulder[2] + SHOULDER_TOP)
        m[side + "_elbow"] = elbow
        m[side + "_hand"] = wrist
        m[side + "_knee"] = (KNEE_FORWARD, knee[1], knee[2])
        m[side + "_foot"] = (FOOT_FORWARD, ankle[1], ankle[2])
        centres[side] = dict(shoulder=shoulder, elbow=elbow, wrist=wrist,
                             hip=hip_joint, knee=knee, ankle=ankle)
    return m, centres


# ---------------------------------------------------------------------------
# SVG helpers.

def esc(t):
    return t.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


class Svg:
    def __init__(self, w, h, title):
        self.w, self.h = w, h
        self.parts = [
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
            f'viewBox="0 0 {w} {h}" font-family="DejaVu Sans, Arial, sans-serif" font-size="13">',
            f"<title>{esc(title)}</title>",
            f'<rect x="0" y="0" width="{w}" height="{h}" fill="#ffffff"/>',
        ]

    def add(self, s):
        self.parts.append(s)

    def line(self, x1, y1, x2, y2, stroke="#000", width=1.0, extra=""):
        self.add(f'<line x1="{x1:.1f}" y1="{y1:.1f}" x2="{x2:.1f}" y2="{y2:.1f}" '
                 f'stroke="{stroke}" stroke-width="{width:.1f}" {extra}/>')

    def circle(self, x, y, r, fill="none", stroke="#000", width=1.0, extra=""):
        self.add(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{r:.1f}" fill="{fill}" '
                 f'stroke="{stroke}" stroke-width="{width:.1f}" {extra}/>')

    def text(self, x, y, t, size=13, anchor="start", weight="normal", fill="#000"):
        self.add(f'<text x="{x:.1f}" y="{y:.1f}" font-size="{size}" text-anchor="{anchor}" '
                 f'font-weight="{weight}" fill="{fill}">{esc(t)}</text>')

    def write(self, name):
        path = os.path.join(HERE, name)
        with open(path, "w", encoding="utf-8") as f:
            f.write("\n".join(self.parts + ["</svg>", ""]))
        print("wrote", path)


BODY = "#c9ced6"
MARKER = "#ffd000"


class View:
    """Metres in a body view (u across, z up) to SVG pixels."""

    def __init__(self, x0, floor_y, px_per_m):
        self.x0, self.floor_y, self.k = x0, floor_y, px_per_m

    def p(self, u, z):
        return self.x0 + u * self.k, self.floor_y - z * self.k


def limb(svg, v, a, b, thick_m):
    (x1, y1), (x2, y2) = v.p(*a), v.p(*b)
    svg.line(x1, y1, x2, y2, stroke=BODY, width=thick_m * v.k, extra='stroke-linecap="round"')


def height_scale(svg, v, u):
    """A vertical scale in metres at body coordinate u, and the floor."""
    x, y0 = v.p(u, 0.0)
    _, y1 = v.p(u, 1.5)
    svg.line(x, y0, x, y1, width=1.5)
    for z in (0.0, 0.5, 1.0, 1.5):
        _, y = v.p(u, z)
        svg.line(x - 5, y, x + 5, y, width=1.5)
        svg.text(x - 9, y + 4, f"{z:.1f} m", size=12, anchor="end")


def scale_bar(svg, x, y, px_per_m, metres, label):
    w = metres * px_per_m
    svg.add(f'<rect x="{x:.1f}" y="{y - 5:.1f}" width="{w / 2:.1f}" height="5" fill="#000"/>')
    svg.add(f'<rect x="{x + w / 2:.1f}" y="{y - 5:.1f}" width="{w / 2:.1f}" height="5" '
            f'fill="#fff" stroke="#000"/>')
    svg.text(x, y + 14, "0", size=11, anchor="middle")
    svg.text(x + w, y + 14, label, size=11, anchor="middle")


def front_silhouette(svg, v, centres, mirror):
    """The body seen from the front (mirror=1: u = y) or the back (mirror=-1)."""
    f = lambda p: (mirror * p[1], p[2])  # noqa: E731
    for side in ("left", "right"):
        c = centres[side]
        limb(svg, v, f(c["hip"]), f(c["knee"]), 0.15)
        limb(svg, v, f(c["knee"]), f(c["ankle"]), 0.11)
        ax, az = f(c["ankle"])
        limb(svg, v, (ax, az), (ax, 0.03), 0.09)
        limb(svg, v, f(c["shoulder"]), f(c["elbow"]), 0.10)
        limb(svg, v, f(c["elbow"]), f(c["wrist"]), 0.08)
        wx, wz = f(c["wrist"])
        limb(svg, v, (wx, wz), (wx + 0.07 * math.copysign(1, wx), wz), 0.07)
    # Torso from the hips to the shoulders, the neck and the head (its top
    # at the head marker's height).
    pts = [(-0.16, PELVIS_H - 0.06), (0.16, PELVIS_H - 0.06),
           (SHOULDER_HALF_WIDTH + 0.03, PELVIS_H + SHOULDER_UP + 0.02),
           (-SHOULDER_HALF_WIDTH - 0.03, PELVIS_H + SHOULDER_UP + 0.02)]
    svg.add('<polygon points="' + " ".join(f"{v.p(u, z)[0]:.1f},{v.p(u, z)[1]:.1f}" for u, z in pts)
            + f'" fill="{BODY}" stroke="none"/>')
    limb(svg, v, (0.0, PELVIS_H + SHOULDER_UP), (0.0, PELVIS_H + SHOULDER_UP + 0.08), 0.10)
    hx, hy = v.p(0.0, PELVIS_H + HEAD_UP - 0.105)
    svg.circle(hx, hy, 0.105 * v.k, fill=BODY, stroke="none")


def marker(svg, x, y, hidden=False):
    if hidden:
        svg.circle(x, y, 7, fill="#ffffff", stroke="#555", width=1.5, extra='stroke-dasharray="3,2"')
    else:
        svg.circle(x, y, 7, fill=MARKER, stroke="#000", width=1.5)


def label(svg, x, y, dx, dy, text, anchor):
    svg.line(x, y, x + dx, y + dy, stroke="#444", width=1.0)
    tx = x + dx + (4 if anchor == "start" else -4 if anchor == "end" else 0)
    svg.text(tx, y + dy + 4, text, size=12, anchor=anchor)


def markers_front():
    m, centres = tpose()
    svg = Svg(1260, 680, "The 13 markers on the actor: front and side views")
    k = 250.0  # pixels per metre
    v = View(420, 600, k)
    svg.text(420, 28, "Front: the actor faces you (their left hand is on your right)",
             size=15, anchor="middle", weight="bold")
    front_silhouette(svg, v, centres, 1)
    height_scale(svg, v, -1.45)
    # (label dx, dy in pixels, anchor) for each marker in the front view.
    place = {
        "head": (60, -20, "start"),
        "chest": (120, -5, "start"),
        "hip": (120, 0, "start"),
        "left_shoulder": (30, -55, "start"),
        "right_shoulder": (-30, -55, "end"),
        "left_elbow": (8, -38, "start"),
        "right_elbow": (-8, -38, "end"),
        "left_hand": (40, 0, "start"),
        "right_hand": (-40, 0, "end"),
        "left_knee": (110, 0, "start"),
        "right_knee": (-110, 0, "end"),
        "left_foot": (100, -10, "start"),
        "right_foot": (-100, -10, "end"),
    }
    for name in JOINTS:
        x, y = v.p(m[name][1], m[name][2])
        dx, dy, anchor = place[name]
        label(svg, x, y, dx, dy, f"{name.replace('_', ' ')} {m[name][2]:.2f} m", anchor)
    for name in JOINTS:
        x, y = v.p(m[name][1], m[name][2])
        marker(svg, x, y)
    fx0, fy = v.p(-1.0, 0.0)
    fx1, _ = v.p(1.0, 0.0)
    svg.line(fx0, fy, fx1, fy, stroke="#777", width=1.0)
    scale_bar(svg, 80, 650, k, 0.5, "0.5 m")

    # Side view from the actor's left: forward (+x) is to the left.
    s = View(1000, 600, k)
    svg.text(1000, 28, "Side: from the actor's left (they face left)",
             size=15, anchor="middle", weight="bold")
    c = centres["left"]
    g = lambda p: (-p[0], p[2])  # noqa: E731
    limb(svg, s, g(c["hip"]), g(c["knee"]), 0.15)
    limb(svg, s, g(c["knee"]), g(c["ankle"]), 0.11)
    limb(svg, s, g(c["ankle"]), (-0.0, 0.03), 0.09)
    limb(svg, s, (0.05, 0.03), (-0.17, 0.03), 0.06)  # the foot, toes forward
    # Torso: back 0.11 m behind the shoulder line, front at the chest and hip markers.
    pts = [(0.12, PELVIS_H - 0.06), (-HIP_FORWARD + 0.005, PELVIS_H - 0.06),
           (-CHEST_FORWARD + 0.005, PELVIS_H + CHEST_UP),
           (-0.05, PELVIS_H + SHOULDER_UP + 0.03), (0.10, PELVIS_H + SHOULDER_UP + 0.03),
           (0.12, PELVIS_H + CHEST_UP)]
    svg.add('<polygon points="' + " ".join(f"{s.p(u, z)[0]:.1f},{s.p(u, z)[1]:.1f}" for u, z in pts)
            + f'" fill="{BODY}" stroke="none"/>')
    limb(svg, s, (0.0, PELVIS_H + SHOULDER_UP), (-0.01, PELVIS_H + SHOULDER_UP + 0.08), 0.10)
    hx, hy = s.p(-0.0, PELVIS_H + HEAD_UP - 0.105)
    svg.circle(hx, hy, 0.105 * k, fill=BODY, stroke="none")
    # The arm points at you: its cross-section at the shoulder's height.
    ax, ay = s.p(0.0, PELVIS_H + SHOULDER_UP)
    svg.circle(ax, ay, 0.05 * k, fill="#b3b9c3", stroke="none")
    side = {
        "head": ("head: on top, 2 cm forward", (70, -20, "start")),
        "chest": ("chest: sternum, 12 cm in front", (-60, 8, "end")),
        "hip": ("hip: front of the pelvis, 11 cm", (-60, 20, "end")),
        "left_shoulder": ("shoulder: on top", (70, -30, "start")),
        "left_knee": ("knee: kneecap, 5 cm in front", (-50, -25, "end")),
        "left_foot": ("foot: instep, 5 cm in front of the ankle", (-40, -35, "end")),
    }
    for name, (text, (dx, dy, anchor)) in side.items():
        x, y = s.p(-m[name][0], m[name][2])
        label(svg, x, y, dx, dy, text, anchor)
    for name in side:
        x, y = s.p(-m[name][0], m[name][2])
        marker(svg, x, y)
    svg.text(1050, 330, "elbow and hand markers:", size=12)
    svg.text(1050, 346, "on the arm, which points", size=12)
    svg.text(1050, 362, "at you in this view", size=12)
    sx0, sy = s.p(0.4, 0.0)
    sx1, _ = s.p(-0.4, 0.0)
    svg.line(sx0, sy, sx1, sy, stroke="#777", width=1.0)
    svg.text(300, 650, "Heights for a 1.75 m actor in the T-pose (the virtual studio's actor, "
             "crates/sim/src/body.rs).", size=12)
    svg.text(300, 668, "Markers: spheres 2 cm across; the drawing shows them larger.", size=12)
    svg.write("markers_front.svg")


def markers_back():
    m, centres = tpose()
    svg = Svg(960, 670, "The 13 markers on the actor: back view")
    k = 250.0
    v = View(500, 600, k)
    svg.text(480, 28, "Back: the actor faces away (their left hand is on your left)",
             size=15, anchor="middle", weight="bold")
    front_silhouette(svg, v, centres, -1)
    height_scale(svg, v, -1.8)
    front_only = {"chest", "hip", "left_knee", "right_knee", "left_foot", "right_foot"}
    place = {
        "head": (60, -20, "start", "head (top of the head)"),
        "left_shoulder": (-30, -55, "end", "left shoulder (top)"),
        "right_shoulder": (30, -55, "start", "right shoulder (top)"),
        "left_elbow": (-8, -38, "end", "left elbow (back of the elbow)"),
        "right_elbow": (8, -38, "start", "right elbow (back of the elbow)"),
        "left_hand": (-40, 0, "end", "left hand (back of the wrist)"),
        "right_hand": (40, 0, "start", "right hand (back of the wrist)"),
        "chest": (120, -5, "start", "chest (on the front)"),
        "hip": (120, 0, "start", "hip (on the front)"),
        "left_knee": (-110, 0, "end", "left knee (front)"),
        "right_knee": (110, 0, "start", "right knee (front)"),
        "left_foot": (-100, -10, "end", "left foot (front)"),
        "right_foot": (100, -10, "start", "right foot (front)"),
    }
    for name in JOINTS:
        x, y = v.p(-m[name][1], m[name][2])
        dx, dy, anchor, text = place[name]
        label(svg, x, y, dx, dy, text, anchor)
    for name in JOINTS:
        x, y = v.p(-m[name][1], m[name][2])
        marker(svg, x, y, hidden=name in front_only)
    fx0, fy = v.p(-1.0, 0.0)
    fx1, _ = v.p(1.0, 0.0)
    svg.line(fx0, fy, fx1, fy, stroke="#777", width=1.0)
    scale_bar(svg, 80, 650, k, 0.5, "0.5 m")
    marker(svg, 330, 645)
    svg.text(342, 649, "seen from behind", size=12)
    marker(svg, 490, 645, hidden=True)
    svg.text(502, 649, "on the front, hidden here", size=12)
    svg.write("markers_back.svg")


# ---------------------------------------------------------------------------
# The studio (crates/geometry/src/rig.rs, `STUDIO_CENTRE_M` and `ring_rig`).
STUDIO_CENTRE = (0.605, 0.4235)  # the floor target's middle, metres
RING_RADIUS = 3.0                 # radius_mm = 3000.0
CAMERA_HEIGHT = 2.2               # position z 2200.0 mm
AIM_HEIGHT = 1.0                  # look_at z 1000.0 mm
ANGLE_OFFSET = 0.3                # angle = TAU * i / count + 0.3
WIDTH_PX, HEIGHT_PX = 1640, 1232
FX = FY = 1355.0
DISTORTION = (0.14, -0.32, 0.0006, -0.0004, 0.18)  # k1, k2, p1, p2, k3
# The floor target (docs/design.md): 12 x 9 squares of 121 mm, inner corner
# (0, 0) at the world origin, so its outer edge is one square beyond.
SQUARE = 0.121
# The capture volume (crates/reconstruction/src/intersect.rs, IntersectConfig's
# default volume_min_m / volume_max_m): intersections outside are ignored.
VOLUME_MIN = (-1.395, -1.5765)
VOLUME_MAX = (2.605, 2.4235)
# The scored volume (crates/sim/src/score.rs): 1 m around the centre, 2 m high.
SCORED_RADIUS = 1.0
# Marker heights to check: the T-pose's feet and head markers (body.rs).
_m, _ = tpose()
FEET_H = _m["left_foot"][2]
HEAD_H = _m["head"][2]


def ring(count):
    """Each camera's name, centre and principal point, as ring_rig makes them."""
    cams = []
    for i in range(count):
        angle = 2 * math.pi * i / count + ANGLE_OFFSET
        jitter = i * 1.7
        cams.append(dict(
            name=f"cam{i + 1}",
            pos=(STUDIO_CENTRE[0] + RING_RADIUS * math.cos(angle),
                 STUDIO_CENTRE[1] + RING_RADIUS * math.sin(angle), CAMERA_HEIGHT),
            cx=819.5 + 4.0 * math.sin(jitter),
            cy=615.5 + 3.0 * math.cos(jitter),
        ))
    return cams


def sub(a, b):
    return tuple(x - y for x, y in zip(a, b))


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def norm(a):
    n = math.sqrt(dot(a, a))
    return tuple(x / n for x in a)


def sees(cam, point):
    """Whether the point projects inside the camera's image
    (crates/geometry/src/lib.rs: world_from_camera_rotation, plumb-bob
    distortion, Intrinsics::contains)."""
    z = norm(sub((STUDIO_CENTRE[0], STUDIO_CENTRE[1], AIM_HEIGHT), cam["pos"]))
    x = norm(cross(z, (0.0, 0.0, 1.0)))
    y = cross(z, x)
    d = sub(point, cam["pos"])
    pc = (dot(d, x), dot(d, y), dot(d, z))
    if pc[2] <= 0.3:  # intersections need 30 cm in front of the camera
        return False
    a, b = pc[0] / pc[2], pc[1] / pc[2]
    if abs(a) > 1.2 or abs(b) > 1.0:  # far outside: the polynomial is not valid there
        return False
    k1, k2, p1, p2, k3 = DISTORTION
    r2 = a * a + b * b
    radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 ** 3
    xd = a * radial + 2 * p1 * a * b + p2 * (r2 + 2 * a * a)
    yd = b * radial + p1 * (r2 + 2 * b * b) + 2 * p2 * a * b
    u, v = FX * xd + cam["cx"], FY * yd + cam["cy"]
    return -0.5 <= u < WIDTH_PX - 0.5 and -0.5 <= v < HEIGHT_PX - 0.5


def studio(count, filename):
    cams = ring(count)
    half = 3.8  # metres shown around the centre
    k = 85.0    # pixels per metre
    ox, oy = 40.0, 60.0
    size = 2 * half * k
    svg = Svg(int(ox + size + 440), int(oy + size + 60),
              f"builtin:ring{count} seen from above")

    def p(xw, yw):
        return (ox + (xw - (STUDIO_CENTRE[0] - half)) * k,
                oy + ((STUDIO_CENTRE[1] + half) - yw) * k)

    svg.text(ox, 30, f"builtin:ring{count} from above: {count} cameras, the area they cover",
             size=16, weight="bold")
    # Coverage inside the ring: cells seen by three or more cameras at the
    # feet's and at the head's height.
    step = 0.05
    n = int(2 * half / step)
    for j in range(n):
        yw = STUDIO_CENTRE[1] + half - (j + 0.5) * step
        run_start, run_kind = None, None
        kinds = []
        for i in range(n):
            xw = STUDIO_CENTRE[0] - half + (i + 0.5) * step
            if math.hypot(xw - STUDIO_CENTRE[0], yw - STUDIO_CENTRE[1]) > RING_RADIUS:
                kinds.append(0)  # behind the tripods: nobody stands there
                continue
            low = sum(sees(c, (xw, yw, FEET_H)) for c in cams)
            high = sum(sees(c, (xw, yw, HEAD_H)) for c in cams)
            kinds.append(2 if low >= 3 and high >= 3 else 1 if low >= 3 or high >= 3 else 0)
        kinds.append(-1)
        for i, kind in enumerate(kinds):
            if kind != run_kind:
                if run_kind in (1, 2):
                    x0, y0 = p(STUDIO_CENTRE[0] - half + run_start * step, yw + step / 2)
                    colour = "#7cc47c" if run_kind == 2 else "#d6ecd2"
                    svg.add(f'<rect x="{x0:.2f}" y="{y0:.2f}" width="{(i - run_start) * step * k + 0.3:.2f}" '
                            f'height="{step * k + 0.3:.2f}" fill="{colour}" stroke="none" '
                            'shape-rendering="crispEdges"/>')
                run_start, run_kind = i, kind
    # A 1 m grid with labels (world metres).
    lo_x, hi_x = STUDIO_CENTRE[0] - half, STUDIO_CENTRE[0] + half
    lo_y, hi_y = STUDIO_CENTRE[1] - half, STUDIO_CENTRE[1] + half
    for g in range(math.ceil(lo_x), math.floor(hi_x) + 1):
        x0, y0 = p(g, hi_y)
        _, y1 = p(g, lo_y)
        svg.line(x0, y0, x0, y1, stroke="#bbb", width=0.7)
        svg.text(x0, y1 + 15, f"{g} m", size=11, anchor="middle", fill="#555")
    for g in range(math.ceil(lo_y), math.floor(hi_y) + 1):
        x0, y0 = p(lo_x, g)
        x1, _ = p(hi_x, g)
        svg.line(x0, y0, x1, y0, stroke="#bbb", width=0.7)
        svg.text(x1 + 4, y0 + 4, f"{g} m", size=11, fill="#555")
    svg.add(f'<rect x="{ox:.1f}" y="{oy:.1f}" width="{size:.1f}" height="{size:.1f}" '
            f'fill="none" stroke="#888"/>')
    # The floor target and the world axes at its first inner corner.
    x0, y0 = p(-SQUARE, 8 * SQUARE + SQUARE)
    svg.add(f'<rect x="{x0:.1f}" y="{y0:.1f}" width="{12 * SQUARE * k:.1f}" '
            f'height="{9 * SQUARE * k:.1f}" fill="none" stroke="#000" stroke-width="1.5"/>')
    ax, ay = p(0.0, 0.0)
    svg.line(ax, ay, ax + 0.6 * k, ay, stroke="#c00", width=2)
    svg.line(ax, ay, ax, ay - 0.6 * k, stroke="#070", width=2)
    svg.text(ax + 0.6 * k + 3, ay + 4, "X", size=12, fill="#c00", weight="bold")
    svg.text(ax - 4, ay - 0.6 * k - 3, "Y", size=12, fill="#070", weight="bold", anchor="end")
    svg.circle(ax, ay, 3, fill="#000")
    # The capture volume: intersections outside it are ignored.
    vx0, vy0 = p(VOLUME_MIN[0], VOLUME_MAX[1])
    vx1, vy1 = p(VOLUME_MAX[0], VOLUME_MIN[1])
    svg.add(f'<rect x="{vx0:.1f}" y="{vy0:.1f}" width="{vx1 - vx0:.1f}" height="{vy1 - vy0:.1f}" '
            f'fill="none" stroke="#d2691e" stroke-width="2.5" stroke-dasharray="10,5"/>')
    # The scored volume and the centre (every camera's aim).
    cx, cy = p(*STUDIO_CENTRE)
    svg.circle(cx, cy, SCORED_RADIUS * k, stroke="#1f4e9c", width=2, extra='stroke-dasharray="6,4"')
    svg.line(cx - 6, cy - 6, cx + 6, cy + 6, stroke="#1f4e9c", width=2)
    svg.line(cx - 6, cy + 6, cx + 6, cy - 6, stroke="#1f4e9c", width=2)
    # The ring and the cameras with their aim.
    svg.circle(cx, cy, RING_RADIUS * k, stroke="#999", width=1, extra='stroke-dasharray="2,4"')
    for c in cams:
        x, y = p(c["pos"][0], c["pos"][1])
        svg.line(x, y, cx, cy, stroke="#777", width=1, extra='stroke-dasharray="5,3"')
        dxy = norm((cx - x, cy - y, 0.0))
        back = (x - 22 * dxy[0], y - 22 * dxy[1])
        # A camera: a triangle pointing at the centre.
        tip = (x + 16 * dxy[0], y + 16 * dxy[1])
        left = (x - 9 * dxy[1], y + 9 * dxy[0])
        right = (x + 9 * dxy[1], y - 9 * dxy[0])
        svg.add(f'<polygon points="{tip[0]:.1f},{tip[1]:.1f} {left[0]:.1f},{left[1]:.1f} '
                f'{right[0]:.1f},{right[1]:.1f}" fill="#222"/>')
        svg.text(back[0], back[1] + 4, c["name"], size=12, anchor="middle", weight="bold")
    scale_bar(svg, ox + 12, oy + 22, k, 1.0, "1 m")
    # Legend and the numbers.
    lx, ly = ox + size + 60, oy + 10
    lines = [
        ("title", "What the picture shows"),
        ("sw2", "inside the ring, 3 or more cameras see a marker at"),
        ("", f"the feet's height ({FEET_H:.2f} m) and the head's ({HEAD_H:.2f} m)"),
        ("sw1", "3 or more at one of the two heights only"),
        ("volume", "capture volume: intersections outside are"),
        ("", "ignored ([processing.intersect] volume_min_m,"),
        ("", "volume_max_m; the defaults drawn)"),
        ("circle", "scored volume of the tests: 2 m across, 2 m high"),
        ("cross", "centre: every camera aims here,"),
        ("", f"{AIM_HEIGHT:.1f} m above the floor"),
        ("target", "floor target (12 x 9 squares of 121 mm),"),
        ("", "world origin at its first inner corner"),
        ("", ""),
        ("title", "Cameras (world metres)"),
        ("", f"ring of {RING_RADIUS:.0f} m radius around the centre"),
        ("", f"({STUDIO_CENTRE[0]}, {STUDIO_CENTRE[1]}); each {CAMERA_HEIGHT:.1f} m high"),
    ]
    for c in cams:
        lines.append(("", f"{c['name']}: x {c['pos'][0]:+.2f}, y {c['pos'][1]:+.2f}"))
    lines += [("", ""), ("", "Not counted: the actor's own body"),
              ("", "(it hides markers) and the LEDs' beam.")]
    y = ly
    for kind, t in lines:
        if kind == "title":
            svg.text(lx, y + 4, t, size=13, weight="bold")
        elif kind in ("sw1", "sw2"):
            svg.add(f'<rect x="{lx:.1f}" y="{y - 7:.1f}" width="16" height="12" '
                    f'fill="{"#7cc47c" if kind == "sw2" else "#d6ecd2"}" stroke="#666"/>')
            svg.text(lx + 22, y + 4, t, size=12)
        elif kind == "volume":
            svg.add(f'<rect x="{lx:.1f}" y="{y - 7:.1f}" width="16" height="12" fill="none" '
                    f'stroke="#d2691e" stroke-width="2" stroke-dasharray="4,2"/>')
            svg.text(lx + 22, y + 4, t, size=12)
        elif kind == "circle":
            svg.circle(lx + 8, y - 1, 7, stroke="#1f4e9c", width=2, extra='stroke-dasharray="3,2"')
            svg.text(lx + 22, y + 4, t, size=12)
        elif kind == "cross":
            svg.line(lx + 3, y - 6, lx + 13, y + 4, stroke="#1f4e9c", width=2)
            svg.line(lx + 3, y + 4, lx + 13, y - 6, stroke="#1f4e9c", width=2)
            svg.text(lx + 22, y + 4, t, size=12)
        elif kind == "target":
            svg.add(f'<rect x="{lx:.1f}" y="{y - 7:.1f}" width="16" height="12" fill="none" '
                    f'stroke="#000" stroke-width="1.5"/>')
            svg.text(lx + 22, y + 4, t, size=12)
        else:
            svg.text(lx + 22, y + 4, t, size=12)
        y += 19
    svg.write(filename)


if __name__ == "__main__":
    markers_front()
    markers_back()
    studio(6, "studio_ring6.svg")
    studio(8, "studio_ring8.svg")
