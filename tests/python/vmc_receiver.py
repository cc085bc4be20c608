#!/usr/bin/env python3
"""Independent receiver of the beholder's VMC stream (OSC over UDP), decoded
with python-osc: collects bundles for a while and checks the bone names and
values a VMC application (VSeeFace, Warudo, VNyan, EVMC4U) relies on.

Usage: vmc_receiver.py PORT SECONDS MIN_BUNDLES
Prints one summary line; exits 1 naming what is wrong.
"""
import math
import socket
import sys
import time

from pythonosc.osc_packet import OscPacket

BONES = {
    "Hips", "Spine", "Chest", "Neck", "Head",
    "LeftShoulder", "LeftUpperArm", "LeftLowerArm", "LeftHand",
    "RightShoulder", "RightUpperArm", "RightLowerArm", "RightHand",
    "LeftUpperLeg", "LeftLowerLeg", "LeftFoot",
    "RightUpperLeg", "RightLowerLeg", "RightFoot",
}


def main():
    port, seconds, min_bundles = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.2)
    until = time.time() + seconds
    bundles, problems = 0, []
    heights = []
    while time.time() < until:
        try:
            data, _ = sock.recvfrom(65536)
        except socket.timeout:
            continue
        packet = OscPacket(data)
        seen = set()
        ok_flag = False
        for timed in packet.messages:
            m = timed.message
            if m.address == "/VMC/Ext/OK":
                ok_flag = m.params == [1]
            elif m.address in ("/VMC/Ext/Root/Pos", "/VMC/Ext/Bone/Pos"):
                name, *values = m.params
                if len(values) != 7 or not all(isinstance(v, float) and math.isfinite(v) for v in values):
                    problems.append(f"{m.address} {name}: {values}")
                    continue
                norm = math.sqrt(sum(v * v for v in values[3:]))
                if abs(norm - 1.0) > 1e-3:
                    problems.append(f"{name}: quaternion norm {norm}")
                if m.address == "/VMC/Ext/Root/Pos":
                    heights.append(values[1])
                else:
                    seen.add(name)
                    if max(abs(v) for v in values[:3]) > 1.0:
                        problems.append(f"{name}: bone offset {values[:3]} m")
        missing = BONES - seen
        if missing:
            problems.append(f"bones missing: {sorted(missing)}")
        if not ok_flag:
            problems.append("no /VMC/Ext/OK 1")
        bundles += 1
        if problems:
            break
    if not problems and bundles < min_bundles:
        problems.append(f"only {bundles} bundles in {seconds} s")
    if heights and not all(0.5 < h < 1.5 for h in heights):
        problems.append(f"root height out of 0.5..1.5 m: {min(heights):.2f}..{max(heights):.2f}")
    if problems:
        print("FAIL: " + "; ".join(problems[:3]))
        return 1
    print(f"{bundles} VMC bundles, 19 bones each, root height {min(heights):.2f}..{max(heights):.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
