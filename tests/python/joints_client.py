#!/usr/bin/env python3
"""A plain client of the beholder's output stream (see protocol/README.md):
subscribes to Joints messages and prints the 13 joints of each frame.

Usage: joints_client.py [ENDPOINT] [--frames N] [--timeout S]
ENDPOINT defaults to tcp://127.0.0.1:7004 (the beholder's output_bind).
Each frame prints one line: frame, state, then name=x,y,z in millimetres
(an asterisk marks a joint that is only last known, ? one never seen).
"""
import argparse
import struct
import sys

import zmq

HEADER = struct.Struct("<4sHHHHIQQQ")  # magic, version, type, spotter, reserved, size, frame, epoch, sent
VERSION = 2
JOINTS_TYPE = 7
JOINT = struct.Struct("<dddBB")  # position (m), measured, known
NAMES = [
    "head", "chest", "hip",
    "left_shoulder", "left_elbow", "left_hand",
    "right_shoulder", "right_elbow", "right_hand",
    "left_knee", "left_foot", "right_knee", "right_foot",
]
STATES = ["idle", "matching", "tracking", "lost"]


def decode_joints(payload: bytes):
    """The Joints payload (protocol version 2): trigger time (u64 ns), state
    (u32), 13 joints, the instant they describe (u64 ns)."""
    trigger_ns, state = struct.unpack_from("<QI", payload, 0)
    joints = []
    offset = 12
    for _ in NAMES:
        x, y, z, measured, known = JOINT.unpack_from(payload, offset)
        offset += JOINT.size
        joints.append(((x, y, z), bool(measured), bool(known)))
    (instant_ns,) = struct.unpack_from("<Q", payload, offset)
    offset += 8
    if offset != len(payload):
        raise ValueError(f"Joints payload of {len(payload)} bytes, expected {offset}")
    return trigger_ns, instant_ns, STATES[state], joints


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("endpoint", nargs="?", default="tcp://127.0.0.1:7004")
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--timeout", type=float, default=10.0)
    args = parser.parse_args()
    sock = zmq.Context().socket(zmq.SUB)
    # Only Joints: the first 8 header bytes are magic, version 2, type 7.
    sock.setsockopt(zmq.SUBSCRIBE, b"MMKY" + struct.pack("<HH", VERSION, JOINTS_TYPE))
    sock.setsockopt(zmq.RCVTIMEO, int(args.timeout * 1000))
    sock.connect(args.endpoint)
    shown = 0
    while shown < args.frames:
        try:
            msg = sock.recv()
        except zmq.Again:
            print(f"no Joints from {args.endpoint} within {args.timeout} s", file=sys.stderr)
            return 1
        magic, version, kind, _spotter, _reserved, size, frame, _epoch, _sent = HEADER.unpack_from(msg)
        if magic != b"MMKY" or version != VERSION or kind != JOINTS_TYPE or size != len(msg) - HEADER.size:
            print("skipping a message that is not a valid Joints message", file=sys.stderr)
            continue
        _trigger, _instant, state, joints = decode_joints(msg[HEADER.size:])
        cells = []
        for name, ((x, y, z), measured, known) in zip(NAMES, joints):
            mark = "" if measured else ("*" if known else "?")
            cells.append(f"{name}={x * 1e3:.1f},{y * 1e3:.1f},{z * 1e3:.1f}{mark}")
        print(f"frame {frame} {state} " + " ".join(cells), flush=True)
        shown += 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
