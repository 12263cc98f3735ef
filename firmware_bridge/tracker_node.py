"""The tracker node: detection frames in, filtered POSE messages and tracking status out (docs/tracking.md).

    subscribes  epuck/<arena>/tracker/detections   detection frames (controller.detections)
    publishes   epuck/<arena>/<robot>/pose          POSE message per robot per frame (not while lost)
                epuck/<arena>/<robot>/tracking      UTF-8 JSON status, on change and every status period

A robot id that contains '/' is already "<arena>/<robot>" (the simulator's "a0/r1") and is
published as epuck/<robot id>/...; a bare name is put under --arena. POSE time is the frame's
capture time and the heading is continuous (unwrapped). The Zenoh callback only queues the
payload; decoding and filtering run in the node's own loop.

    python -m firmware_bridge.tracker_node --arena a0 --connect tcp/127.0.0.1:7447 --markers 0=a0/r0,1=a0/r1
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import queue
import signal
import sys
import threading
import time

from controller.bus import messages

from controller.detections import DetectionError, decode_frame
from .tracker import LOST, PoseTracker, TrackerParams

log = logging.getLogger("firmware_bridge.tracker_node")


def detections_key(arena: str) -> str:
    return f"epuck/{arena}/tracker/detections"


def robot_key(arena: str, robot: str, topic: str) -> str:
    return f"epuck/{robot}/{topic}" if "/" in robot else f"epuck/{arena}/{robot}/{topic}"


def parse_markers(text: str) -> dict:
    """``"0=a0/r0,1=a0/r1"`` -> {0: "a0/r0", 1: "a0/r1"}."""
    markers = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        marker, sep, robot = item.partition("=")
        if not sep or not marker.strip().isdigit() or not robot.strip():
            raise ValueError(f"--markers: {item!r} is not MARKER_ID=ROBOT (e.g. 0=a0/r0)")
        if int(marker) in markers:
            raise ValueError(f"--markers: marker {int(marker)} is given twice")
        markers[int(marker)] = robot.strip()
    if not markers:
        raise ValueError("--markers: no MARKER_ID=ROBOT pairs given")
    return markers


class TrackerNode:
    def __init__(self, session, arena: str, markers, params: TrackerParams = TrackerParams(),
                 status_period_s: float = 1.0):
        import zenoh

        self.arena = arena
        self.tracker = PoseTracker(markers, params)
        self.status_period_s = status_period_s
        self.frames = self.malformed = self.published = 0
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._seq = {robot: 0 for robot in self.tracker.markers.values()}
        self._status = {}                   # robot -> (status, wall time published)
        self._clock = None                  # (newest capture time, wall time it arrived)
        octet = zenoh.Encoding.APPLICATION_OCTET_STREAM
        # poses feed the reward observer and status changes are rare: block rather than drop under a burst
        # of load (as the lockstep publishers of controller.bus.session do); both are small, so blocking is brief
        block = zenoh.CongestionControl.BLOCK
        self._pose = {r: session.declare_publisher(robot_key(arena, r, "pose"), encoding=octet, express=True,
                                                   congestion_control=block) for r in self._seq}
        self._tracking = {r: session.declare_publisher(robot_key(arena, r, "tracking"), encoding="application/json",
                                                       congestion_control=block) for r in self._seq}
        self._sub = session.declare_subscriber(detections_key(arena), self._on_sample)

    def _on_sample(self, sample) -> None:
        self._inbox.put(sample.payload.to_bytes())

    def process(self, timeout: float = 0.0) -> int:
        """Handle queued frames (waiting up to ``timeout`` for the first), then publish status changes."""
        handled = 0
        try:
            data = self._inbox.get(timeout=timeout) if timeout > 0 else self._inbox.get_nowait()
            while True:
                self._handle(data)
                handled += 1
                data = self._inbox.get_nowait()
        except queue.Empty:
            pass
        self._publish_status()
        return handled

    def _handle(self, data: bytes) -> None:
        try:
            frame = decode_frame(data)
        except DetectionError as exc:
            self.malformed += 1
            log.warning("dropped a detection frame: %s", exc)
            return
        self.frames += 1
        newest = self._clock is None or frame.t > self._clock[0]
        self.tracker.update(frame.detections)
        if not newest:
            return                          # a late frame: its detections were dropped or are older news
        self._clock = (frame.t, time.monotonic())
        for robot, pose in self.tracker.poses(frame.t).items():
            if pose.status == LOST:
                continue
            self._pose[robot].put(messages.encode(messages.POSE, self._seq[robot], frame.t, pose.pose))
            self._seq[robot] += 1
            self.published += 1

    def now(self) -> float:
        """The tracker clock now: the newest capture time plus the wall time since it arrived."""
        if self._clock is None:
            return -math.inf
        return self._clock[0] + (time.monotonic() - self._clock[1])

    def _publish_status(self) -> None:
        wall = time.monotonic()
        t = self.now()
        for robot, pose in self.tracker.poses(t).items():
            previous = self._status.get(robot)
            if previous and previous[0] == pose.status and wall - previous[1] < self.status_period_s:
                continue
            counts = self.tracker.tracks[pose.marker_id].counts
            status = {"robot": robot, "marker_id": pose.marker_id, "status": pose.status,
                      "t": t if math.isfinite(t) else None,
                      "age_s": pose.age_s if math.isfinite(pose.age_s) else None,
                      "position_std_m": pose.position_std_m if math.isfinite(pose.position_std_m) else None,
                      **counts}
            self._tracking[robot].put(json.dumps(status))
            self._status[robot] = (pose.status, wall)

    def run(self, stop: threading.Event, poll_s: float = 0.05) -> None:
        while not stop.is_set():
            self.process(timeout=poll_s)

    def close(self) -> None:
        self._sub.undeclare()
        for pub in (*self._pose.values(), *self._tracking.values()):
            pub.undeclare()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m firmware_bridge.tracker_node",
                                description="Filter overhead-tracker detections into robot poses on the bus.")
    p.add_argument("--arena", required=True, help="arena name: detections come on epuck/<arena>/tracker/detections")
    p.add_argument("--markers", help="MARKER_ID=ROBOT pairs, e.g. 0=a0/r0,1=a0/r1")
    p.add_argument("--lab", help="a lab file (hw_configs/*/lab.toml): markers and Zenoh endpoints from it")
    p.add_argument("--connect", action="append", default=[], help="Zenoh endpoint to connect to (repeatable)")
    p.add_argument("--listen", action="append", default=[], help="Zenoh endpoint to listen on (repeatable)")
    p.add_argument("--mode", choices=("peer", "client"), default="peer")
    d = TrackerParams()
    p.add_argument("--position-noise", type=float, default=d.position_noise_m, help="camera position std, m")
    p.add_argument("--heading-noise", type=float, default=d.heading_noise_rad, help="camera heading std, rad")
    p.add_argument("--gate-probability", type=float, default=d.gate_probability, help="chi-square gate (3 dof)")
    p.add_argument("--max-coast", type=float, default=d.max_coast_s, help="s without detections before 'lost'")
    p.add_argument("--duration", type=float, default=None, help="exit after this many seconds (default: run)")
    return p


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    try:
        markers, connect, mode = _markers_and_endpoints(args)
        params = TrackerParams(position_noise_m=args.position_noise, heading_noise_rad=args.heading_noise,
                               gate_probability=args.gate_probability, max_coast_s=args.max_coast,
                               coast_after_s=min(TrackerParams.coast_after_s, args.max_coast))
    except ValueError as exc:
        print(f"tracker_node: {exc}", file=sys.stderr)
        return 2
    import zenoh

    from controller.bus.session import session_config

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with zenoh.open(session_config(mode=mode, listen=args.listen, connect=connect)) as session:
        node = TrackerNode(session, args.arena, markers, params)
        log.info("tracking markers %s; detections on %s", markers, detections_key(args.arena))
        timer = threading.Timer(args.duration, stop.set) if args.duration is not None else None
        if timer:
            timer.daemon = True
            timer.start()
        try:
            node.run(stop)
        finally:
            node.close()
            if timer:
                timer.cancel()
    log.info("stopped after %d frames (%d malformed), %d poses published", node.frames, node.malformed,
             node.published)
    return 0


def _markers_and_endpoints(args):
    connect, mode = list(args.connect), args.mode
    if args.lab:
        from .config import ConfigError, load_lab
        try:
            lab = load_lab(args.lab)
        except ConfigError as exc:
            raise ValueError(str(exc)) from None
        markers = {r.marker_id: r.id for r in lab.robots}
        connect = connect or list(lab.zenoh_connect)
        mode = "client" if lab.zenoh_mode == "client" and not args.connect else mode
    else:
        markers = None
    if args.markers:
        markers = parse_markers(args.markers)
    if not markers:
        raise ValueError("give --markers MARKER_ID=ROBOT,... or --lab LAB_FILE")
    return markers, connect, mode


if __name__ == "__main__":
    sys.exit(main())
