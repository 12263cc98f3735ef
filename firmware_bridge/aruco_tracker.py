"""An ArUco overhead tracker: webcam images in, detection frames on the bus out (docs/tracking.md).

Needs OpenCV with the aruco module (``pip install .[camera]``); it is imported only when the
tracker runs, so the rest of the toolkit (and the homography below) works without it.

Calibration: the lab file's ``arena.corners_px`` are the pixel positions of the arena corners
(0, H), (W, H), (W, 0), (0, 0) in that order -- top-left, top-right, bottom-right,
bottom-left of the image when the arena's y axis points up the image, which keeps the arena
frame right-handed (headings CCW seen from above). A homography maps pixels to metres on the
floor plane. A marker's heading is the direction from its centre to the middle of its top
edge (ArUco corners 0 and 1): stick markers with their top edge towards the robot's front,
or pass --heading-offset-deg.

    python -m firmware_bridge.aruco_tracker --lab hw_configs/example_lab/lab.toml --arena a0 --camera 0
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time

import numpy as np

from controller.detections import encode_frame
from .tracker_node import detections_key

INSTALL_HINT = "aruco_tracker: OpenCV with ArUco is not installed: pip install .[camera]"


def homography(corners_px, arena_size_m) -> np.ndarray:
    """3x3 H with [x, y, 1] ~ H [u, v, 1]: pixels (u, v) -> arena metres, from the 4 corner pixels."""
    src = np.asarray(corners_px, dtype=np.float64)
    if src.shape != (4, 2) or not np.all(np.isfinite(src)):
        raise ValueError(f"corners_px must be 4 finite [u, v] pixel pairs, got {corners_px!r}")
    width, height = (float(v) for v in arena_size_m)
    if not (width > 0 and height > 0):
        raise ValueError(f"arena size must be positive, got {arena_size_m!r}")
    dst = np.array([[0.0, height], [width, height], [width, 0.0], [0.0, 0.0]])
    a = np.zeros((8, 8))
    b = np.zeros(8)
    for k, ((u, v), (x, y)) in enumerate(zip(src, dst)):
        a[2 * k] = [u, v, 1, 0, 0, 0, -u * x, -v * x]
        a[2 * k + 1] = [0, 0, 0, u, v, 1, -u * y, -v * y]
        b[2 * k], b[2 * k + 1] = x, y
    if np.linalg.cond(a) > 1e12:
        raise ValueError(f"corners_px {corners_px!r} are degenerate (three on a line, or repeated)")
    return np.append(np.linalg.solve(a, b), 1.0).reshape(3, 3)


def to_arena(h: np.ndarray, points_px) -> np.ndarray:
    """(n, 2) pixels -> (n, 2) arena metres."""
    p = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
    q = np.c_[p, np.ones(len(p))] @ h.T
    return q[:, :2] / q[:, 2:3]


def marker_pose(h: np.ndarray, marker_corners_px, heading_offset: float = 0.0) -> tuple:
    """ArUco corners (4, 2) in pixels (top-left, top-right, bottom-right, bottom-left) -> (x, y, heading)."""
    c = to_arena(h, marker_corners_px)
    if c.shape != (4, 2):
        raise ValueError(f"a marker has 4 corners, got {len(c)}")
    centre = c.mean(axis=0)
    front = 0.5 * (c[0] + c[1]) - centre
    heading = math.atan2(front[1], front[0]) + heading_offset
    return float(centre[0]), float(centre[1]), math.remainder(heading, 2.0 * math.pi)


def _load_cv2():
    try:
        import cv2
        cv2.aruco.getPredefinedDictionary  # noqa: B018  (the plain opencv wheels have no aruco)
    except (ImportError, AttributeError):
        return None
    return cv2


def _detector(cv2, dictionary: str):
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    if hasattr(cv2.aruco, "ArucoDetector"):                 # OpenCV >= 4.7
        detector = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters())
        return lambda gray: detector.detectMarkers(gray)[:2]
    params = cv2.aruco.DetectorParameters_create()
    return lambda gray: cv2.aruco.detectMarkers(gray, d, parameters=params)[:2]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m firmware_bridge.aruco_tracker",
                                description="Detect ArUco markers on a webcam and publish detection frames.")
    p.add_argument("--arena", required=True)
    p.add_argument("--lab", help="lab file: arena size, corners_px and Zenoh endpoints")
    p.add_argument("--corners", help="u,v;u,v;u,v;u,v pixels of arena corners (0,H) (W,H) (W,0) (0,0)")
    p.add_argument("--arena-size", help="W,H in metres (with --corners)")
    p.add_argument("--camera", default="0", help="camera index or a video file/URL")
    p.add_argument("--dictionary", default="DICT_4X4_100")
    p.add_argument("--heading-offset-deg", type=float, default=0.0)
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--mode", choices=("peer", "client"), default="peer")
    return p


def _calibration(args):
    if args.corners:
        corners = [[float(v) for v in pair.split(",")] for pair in args.corners.split(";")]
        size = [float(v) for v in (args.arena_size or "").split(",") if v]
        return homography(corners, size), list(args.connect)
    if not args.lab:
        raise ValueError("give --lab LAB_FILE or --corners and --arena-size")
    from .config import load_lab
    lab = load_lab(args.lab)
    if not lab.corners_px:
        raise ValueError(f"{args.lab}: arena.corners_px is not set (the camera calibration)")
    return homography(lab.corners_px, lab.arena_size_m), list(args.connect) or list(lab.zenoh_connect)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    cv2 = _load_cv2()
    if cv2 is None:
        print(INSTALL_HINT, file=sys.stderr)
        return 2
    try:
        h, connect = _calibration(args)
    except ValueError as exc:
        print(f"aruco_tracker: {exc}", file=sys.stderr)
        return 2
    import zenoh

    from controller.bus.session import session_config

    camera = cv2.VideoCapture(int(args.camera) if args.camera.isdigit() else args.camera)
    if not camera.isOpened():
        print(f"aruco_tracker: cannot open camera {args.camera!r}", file=sys.stderr)
        return 1
    detect = _detector(cv2, args.dictionary)
    offset = math.radians(args.heading_offset_deg)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    key, seq = detections_key(args.arena), 0
    try:
        with zenoh.open(session_config(mode=args.mode, connect=connect)) as session:
            while not stop.is_set():
                ok, image = camera.read()
                t = time.time()              # capture time on the wall clock, as real robots use
                if not ok:
                    print("aruco_tracker: the camera stopped delivering images", file=sys.stderr)
                    return 1
                corners, ids = detect(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
                found = [] if ids is None else [
                    (int(i), *marker_pose(h, c.reshape(4, 2), offset)) for i, c in zip(ids.ravel(), corners)]
                session.put(key, encode_frame(seq, t, found))
                seq += 1
    finally:
        camera.release()
    return 0


if __name__ == "__main__":
    sys.exit(main())
