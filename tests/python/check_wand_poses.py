#!/usr/bin/env python3
"""Independent check of a wand calibration's pose files against the rig
they should have found.

Reads the rig TOML (each camera's position and look-at point in mm, as
`mimikry-sim` simulated it; the camera frame is OpenCV's, X right, Y down,
Z forward, image x horizontal), builds each camera's true rotation itself,
reads `DIR/<name>.pose.toml` and `INTRINSICS/<name>.yaml`, and projects a
grid of points through the capture volume with OpenCV's `projectPoints`
using the true pose and the calibrated one.

Usage: check_wand_poses.py RIG.toml POSE_DIR INTRINSICS_DIR
Prints one line `worst_centre_mm worst_angle_deg worst_px` and exits 0, or
explains and exits 1.
"""
import sys
import tomllib

import cv2
import numpy as np


def matrix(text, key):
    """The `data` of the `key:` block of a camera_info YAML (a block or a
    flow list; PyYAML is not needed for so little)."""
    lines = text.splitlines()
    at = next(i for i, l in enumerate(lines) if l.strip() == key + ":")
    data = next(i for i in range(at + 1, len(lines)) if lines[i].strip().startswith("data:"))
    flow = lines[data].split("data:", 1)[1].strip()
    if flow.startswith("["):
        return np.array([float(v) for v in flow.strip("[]").split(",")], float)
    values = []
    for line in lines[data + 1 :]:
        item = line.strip()
        if not item.startswith("- "):
            break
        values.append(float(item[2:]))
    return np.array(values, float)


def true_rotation(position, look_at):
    z = np.asarray(look_at, float) - np.asarray(position, float)
    z /= np.linalg.norm(z)
    up = np.array([0.0, 1.0, 0.0]) if abs(z[2]) > 0.999999 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])  # world_from_camera


def main() -> int:
    rig_path, pose_dir, intrinsics_dir = sys.argv[1:4]
    with open(rig_path, "rb") as f:
        rig = tomllib.load(f)
    grid = np.array(
        [[x, y, z] for x in np.linspace(-700, 1900, 6) for y in np.linspace(-900, 1700, 6) for z in (100, 1000, 1900)],
        float,
    )
    worst = [0.0, 0.0, 0.0]
    for cam in rig["camera"]:
        name = cam["name"]
        if cam.get("roll_deg"):
            print(f"{name}: rolled cameras are not checked here")
            return 1
        with open(f"{pose_dir}/{name}.pose.toml", "rb") as f:
            pose = tomllib.load(f)
        with open(f"{intrinsics_dir}/{name}.yaml") as f:
            info = f.read()
        k = matrix(info, "camera_matrix").reshape(3, 3)
        dist = matrix(info, "distortion_coefficients")
        r_true = true_rotation(cam["position"], cam["look_at"])
        c_true = np.asarray(cam["position"], float)
        r_found = np.array(pose["rotation_world_from_camera"], float)
        c_found = np.asarray(pose["camera_centre_mm"], float)
        if np.abs(np.asarray(pose["translation_world_from_camera_mm"]) - c_found).max() > 1e-9:
            print(f"{name}: translation_world_from_camera_mm differs from camera_centre_mm")
            return 1
        centre_mm = float(np.linalg.norm(c_found - c_true))
        cos = (np.trace(r_true.T @ r_found) - 1.0) / 2.0
        angle_deg = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
        pixels = []
        for r, c in ((r_true, c_true), (r_found, c_found)):
            # OpenCV wants camera_from_world.
            rvec, _ = cv2.Rodrigues(r.T)
            tvec = -r.T @ c
            px, _ = cv2.projectPoints(grid, rvec, tvec, k, dist)
            pixels.append(px.reshape(-1, 2))
        in_front = (grid - c_true) @ r_true[:, 2] > 100
        px_err = float(np.linalg.norm(pixels[0] - pixels[1], axis=1)[in_front].max())
        worst = [max(worst[0], centre_mm), max(worst[1], angle_deg), max(worst[2], px_err)]
    print(f"{worst[0]:.4f} {worst[1]:.5f} {worst[2]:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
