#!/usr/bin/env python3
"""Independent check of a rendered chessboard: OpenCV finds the corners of
IMAGE.pgm and they are compared with the true projections in
IMAGE.corners.csv (written by `mimikry-sim board`).

Usage: check_board_corners.py IMAGE.pgm COLSxROWS
Prints one line `mean_px max_px win` and exits 0, or explains and exits 1.
"""
import csv
import sys

import cv2
import numpy as np


def main() -> int:
    image_path, spec = sys.argv[1], sys.argv[2]
    cols, rows = (int(v) for v in spec.lower().split("x"))
    grey = cv2.imread(image_path, cv2.IMREAD_GRAYSCALE)
    if grey is None:
        print(f"{image_path}: OpenCV cannot read the image")
        return 1
    corners_path = image_path[: -len(".pgm")] + ".corners.csv"
    with open(corners_path, newline="") as f:
        truth = np.array([[float(r["x_px"]), float(r["y_px"])] for r in csv.DictReader(f)])
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(grey, (cols, rows), flags=flags)
    if not found:
        print(f"{image_path}: findChessboardCorners found no {spec} board")
        return 1
    # A sub-pixel window that fits the squares: about a third of the
    # smallest distance between neighbouring true corners.
    d = np.linalg.norm(truth[:, None, :] - truth[None, :, :], axis=2)
    d[d == 0] = np.inf
    win = int(max(2, min(11, round(d.min(axis=1).min() / 3))))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 0.001)
    corners = cv2.cornerSubPix(grey, corners, (win, win), (-1, -1), criteria).reshape(-1, 2)
    # OpenCV's corner order may come out rotated: compare nearest neighbours.
    errors = np.linalg.norm(corners[:, None, :] - truth[None, :, :], axis=2).min(axis=1)
    print(f"{errors.mean():.4f} {errors.max():.4f} {win}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
