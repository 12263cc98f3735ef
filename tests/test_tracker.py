"""Overhead-pose tracking: the Kalman tracker, the simulated camera, the detection codec, the ArUco homography."""
import itertools
import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.bus import messages
from controller.bus.session import session_config
from firmware_bridge import aruco_tracker, tracker_node
from controller.detections import HEADER, RECORD, Detection, DetectionError, decode_frame, encode_frame
from firmware_bridge.tracker import COASTING, LOST, TRACKING, PoseTracker, TrackerParams, wrap
from firmware_bridge.tracker_node import TrackerNode, detections_key
from sim_backend.backend import SimBackend
from sim_backend.overhead_camera import CameraParams, OverheadCamera

ROBOTS = {3: "a0/r0", 7: "a0/r1"}
FPS = 30


def errors(pose, truth):
    return math.hypot(pose[0] - truth[0], pose[1] - truth[1]), abs(math.remainder(pose[2] - truth[2], 2 * math.pi))


def wandering_run(camera_params, seed=3, seconds=20.0, params=TrackerParams(), change_s=0.5):
    """Two simulated e-pucks on random piecewise-constant wheel speeds, seen by the camera, filtered."""
    sim = SimBackend(n_arenas=1, robots_per_arena=2, arena_size=(1.2, 1.0), seed=seed, physics_dt=1 / 60)
    sim.place(0, (0.4, 0.5, 0.0))
    sim.place(1, (0.8, 0.5, 2.0))
    rng = np.random.default_rng(seed)
    camera = OverheadCamera(list(ROBOTS), camera_params, seed=seed)
    tracker = PoseTracker(ROBOTS, params)
    out = {"raw": [], "raw_heading": [], "filtered": [], "filtered_heading": [], "outliers": 0, "frames": 0}
    for k in range(int(seconds * FPS)):
        if k % round(change_s * FPS) == 0:
            sim.set_wheel_speeds(rng.uniform(-800, 800, (2, 2)))
        sim.advance(1 / FPS)
        for frame in camera.step(sim.time(), sim.poses()):
            out["frames"] += 1
            out["outliers"] += len(frame.outliers)
            tracker.update(frame.detections)
            for d in frame.detections:
                if d.marker_id not in frame.outliers:
                    i = list(ROBOTS).index(d.marker_id)
                    pos, head = errors((d.x, d.y, d.heading), frame.truth[i])
                    out["raw"].append(pos)
                    out["raw_heading"].append(head)
            for i, pose in enumerate(tracker.poses(frame.t).values()):
                assert pose.status != LOST
                pos, head = errors(pose.pose, frame.truth[i])
                out["filtered"].append(pos)
                out["filtered_heading"].append(head)
    out["tracker"] = tracker
    return out


def rmse(values):
    return float(np.sqrt(np.mean(np.square(values))))


def test_filtered_positions_beat_the_raw_detections():
    # measured (seed 3, 20 s, 2 robots, 2 mm / 0.05 rad noise, 5 % dropouts): raw 2.84 mm, filtered 1.99 mm
    run = wandering_run(CameraParams(outlier_probability=0.0))
    raw, filtered = rmse(run["raw"]), rmse(run["filtered"])
    print(f"position RMSE raw {raw * 1e3:.2f} mm, filtered {filtered * 1e3:.2f} mm; heading RMSE raw "
          f"{rmse(run['raw_heading']):.4f} rad, filtered {rmse(run['filtered_heading']):.4f} rad")
    assert 2.6e-3 < raw < 3.1e-3                     # the camera's 2 mm per axis -> 2.83 mm expected
    assert filtered < 0.8 * raw                       # measured ratio 0.70
    assert rmse(run["filtered_heading"]) < 0.95 * rmse(run["raw_heading"])   # measured 0.043 vs 0.050


def test_injected_outliers_are_rejected():
    run = wandering_run(CameraParams(outlier_probability=0.05, outlier_jump_m=0.2), seed=4, seconds=15.0)
    counts = [track.counts for track in run["tracker"].tracks.values()]
    rejected = sum(c["rejected"] for c in counts)
    worst = max(run["filtered"])
    print(f"{run['outliers']} outliers injected in {run['frames']} frames, {rejected} detections rejected, "
          f"filtered position RMSE {rmse(run['filtered']) * 1e3:.2f} mm, worst {worst * 1e3:.1f} mm")
    assert run["outliers"] >= 30
    assert rejected >= run["outliers"]                 # every jump of 0.2-0.4 m is far outside the gate
    assert rejected <= run["outliers"] + 5             # and hardly any true detection is lost to the gate
    assert all(c["started"] == 1 for c in counts)      # no track was restarted by outliers
    assert worst < 0.012 and rmse(run["filtered"]) < 3e-3


def spin(direction, seconds=6.0, rate=3.0):
    """A robot spinning on the spot at ``rate`` rad/s through +-pi many times; headings reported wrapped."""
    camera = OverheadCamera([0], CameraParams(dropout_probability=0.1, outlier_probability=0.0, latency_s=0.0),
                            seed=11)
    tracker = PoseTracker({0: "r"})
    start = 3.0
    headings, truths = [], []
    for k in range(int(seconds * FPS)):
        t = k / FPS
        truth = start + direction * rate * t
        for frame in camera.step(t, [(0.5, 0.5, truth)]):
            tracker.update(frame.detections)
            pose = tracker.poses(frame.t)["r"]
            headings.append(pose.heading)
            truths.append(truth)
            assert -math.pi < pose.heading_wrapped <= math.pi
    return np.array(headings), np.array(truths)


@pytest.mark.parametrize("direction", [1, -1])
def test_heading_stays_continuous_when_spinning_through_pi(direction):
    headings, truths = spin(direction)
    steps = np.diff(headings)
    assert np.max(np.abs(steps)) < 0.5                 # 3 rad/s at 30 fps is 0.1 rad a frame: no 2 pi jumps
    assert np.max(np.abs(steps - np.diff(truths))) < 0.3   # each step follows the true one (noise 0.05 rad)
    turned = headings[-1] - headings[0]
    assert abs(turned - (truths[-1] - truths[0])) < 0.1          # 17.4 rad: almost 3 turns through +-pi
    offset = headings - truths                          # same unwrapped track, up to a whole number of turns
    turns = np.median(offset) / (2 * math.pi)
    assert np.ptp(offset[10:]) < 0.3 and abs(turns - round(turns)) < 0.02


def straight_track(tracker, t0, t1, speed=0.1):
    for k in range(round(t0 * FPS), round(t1 * FPS)):
        t = k / FPS
        tracker.update([Detection(0, 0.2 + speed * t, 0.5, 0.0, t)])
    return (round(t1 * FPS) - 1) / FPS


def test_coasting_through_dropouts_then_lost_after_max_coast():
    tracker = PoseTracker({0: "r"}, TrackerParams(coast_after_s=0.1, max_coast_s=0.5))
    last = straight_track(tracker, 0.0, 2.0)
    fix = tracker.poses(last)["r"]
    assert fix.status == TRACKING and abs(fix.vx - 0.1) < 0.01
    stds = []
    for dt, status in ((0.05, TRACKING), (0.2, COASTING), (0.45, COASTING), (0.55, LOST), (3.0, LOST)):
        pose = tracker.poses(last + dt)["r"]
        assert pose.status == status, (dt, pose)
        truth_x = 0.2 + 0.1 * (last + dt)
        if status != LOST:
            assert abs(pose.x - truth_x) < 0.003         # predicted along the velocity through the gap
            stds.append(pose.position_std_m)
        else:                                            # a lost robot holds its last fix, no extrapolation
            assert pose.x == pytest.approx(fix.x) and pose.position_std_m == math.inf
    assert stds == sorted(stds) and stds[-1] > 2 * stds[0]
    straight_track(tracker, 4.0, 4.5)                    # seen again: the track restarts
    assert tracker.tracks[0].counts["started"] == 2
    assert tracker.poses(4.5)["r"].status == TRACKING


def test_a_detection_after_a_short_gap_is_taken_without_restart():
    tracker = PoseTracker({0: "r"})
    straight_track(tracker, 0.0, 1.0)
    straight_track(tracker, 1.3, 1.6)                    # 0.3 s of missed frames < max_coast_s
    assert tracker.tracks[0].counts["started"] == 1 and tracker.tracks[0].counts["rejected"] == 0


def test_old_and_out_of_order_detections_are_dropped():
    tracker = PoseTracker({0: "r"})
    last = straight_track(tracker, 0.0, 1.0)
    before = tracker.poses(last)["r"]
    summary = tracker.update([Detection(0, 5.0, 5.0, 1.0, last - 0.2), Detection(0, 5.0, 5.0, 1.0, last)])
    assert summary == {"dropped_old": 2}
    assert tracker.poses(last)["r"] == before
    # a camera whose latency jitters by more than a frame period delivers frames out of order
    run_camera = OverheadCamera([0], CameraParams(latency_s=0.05, latency_jitter_s=0.1, outlier_probability=0.0),
                                seed=2)
    tracker = PoseTracker({0: "r"})
    worst = 0.0
    for k in range(120):
        t = k / FPS
        truth = (0.2 + 0.1 * t, 0.5, 0.0)
        for frame in run_camera.step(t, [truth]):
            tracker.update(frame.detections)
            pose = tracker.poses(t)["r"]
            worst = max(worst, abs(pose.x - truth[0]))
    dropped = tracker.tracks[0].counts["dropped_old"]
    assert dropped > 10 and worst < 0.015            # predicted up to 0.15 s past the newest frame: measured 10 mm


def test_two_detections_of_one_marker_in_a_frame_use_the_closer_one():
    tracker = PoseTracker({0: "r"})
    last = straight_track(tracker, 0.0, 1.0)
    t = last + 1 / FPS
    tracker.update([Detection(0, 0.9, 0.9, 2.0, t), Detection(0, 0.2 + 0.1 * t, 0.5, 0.0, t)])
    assert abs(tracker.poses(t)["r"].x - (0.2 + 0.1 * t)) < 0.003
    assert tracker.tracks[0].counts["rejected"] == 1


def _matrix_filter(params, frames):
    """The textbook 6-state constant-velocity Kalman filter, state [x, vx, y, vy, heading, omega], as
    matrices (the form docs/tracking.md states): each frame's (t, z) -> the filtered state after it."""
    def cv(dt, var):
        return np.array([[1.0, dt], [0.0, 1.0]]), var * np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]])
    h = np.zeros((3, 6))
    h[0, 0] = h[1, 2] = h[2, 4] = 1.0
    r = np.diag([params.position_noise_m ** 2] * 2 + [params.heading_noise_rad ** 2])
    (t0, z0), out = frames[0], []
    x = np.array([z0[0], 0.0, z0[1], 0.0, z0[2], 0.0])
    p = np.diag([params.position_noise_m ** 2, params.initial_speed_std ** 2] * 2
                + [params.heading_noise_rad ** 2, params.initial_turn_std ** 2])
    for t, z in frames[1:]:
        f, q = np.zeros((6, 6)), np.zeros((6, 6))
        for k, var in enumerate((params.accel_noise ** 2, params.accel_noise ** 2, params.angular_accel_noise ** 2)):
            f[2 * k:2 * k + 2, 2 * k:2 * k + 2], q[2 * k:2 * k + 2, 2 * k:2 * k + 2] = cv(t - t0, var)
        x, p = f @ x, f @ p @ f.T + q
        y = np.asarray(z, dtype=float) - h @ x
        y[2] = wrap(y[2])
        s = h @ p @ h.T + r
        k = p @ h.T @ np.linalg.inv(s)
        x, p, t0 = x + k @ y, (np.eye(6) - k @ h) @ p, t
        out.append(x.copy())
    return out


def test_the_filter_is_the_documented_six_state_kalman_filter_during_a_tight_turn():
    """The per-axis filter gives the matrix filter's estimates (to rounding) on a robot in a tight
    dance-like turn (0.05 m/s on a 5 cm radius, 1 rad/s) through +-pi, with camera noise."""
    rng = np.random.default_rng(5)
    params = TrackerParams()
    frames = []
    for k in range(300):
        t = k / FPS
        truth = (1.0 + 0.05 * math.sin(t), 1.0 - 0.05 * math.cos(t), t + 2.5)
        frames.append((t, (truth[0] + rng.normal(0, 0.002), truth[1] + rng.normal(0, 0.002),
                           wrap(truth[2] + rng.normal(0, 0.05)))))
    tracker = PoseTracker({0: "r"}, params)
    expected = _matrix_filter(params, frames)
    for (t, z), want in zip(frames, [None] + expected):
        assert tracker.update([Detection(0, *z, t)]) in ({"accepted": 1}, {"started": 1})
        if want is not None:
            got = tracker.poses(t)["r"]
            assert np.allclose([got.x, got.vx, got.y, got.vy, got.heading, got.omega], want, rtol=0, atol=1e-9)


def test_the_filter_keeps_up_with_the_camera_at_the_dry_runs_clock_scale():
    """At 30 fps and clock scale 5 the tracker node gets 150 frames a wall second: filtering two
    robots' frame must take well under a millisecond of CPU, or the node falls behind the camera
    and the poses it publishes grow old without bound (docs/tracking.md, "Cost"). The matrix
    filter this replaced took about 5 ms a frame."""
    camera = OverheadCamera(list(ROBOTS), seed=2)
    frames = []
    for k in range(600):
        t = k / FPS
        frames += camera.step(t, np.array([[0.5 + 0.05 * t, 0.5, 0.3 * t], [0.8, 0.5 + 0.02 * t, -t]]))
    tracker = PoseTracker(ROBOTS)
    start = time.process_time()
    for frame in frames:
        tracker.update(frame.detections)
        tracker.poses(frame.t)
    per_frame_s = (time.process_time() - start) / len(frames)
    assert per_frame_s < 1e-3, f"{per_frame_s * 1e3:.2f} ms of CPU per frame"


def test_tracker_inputs_are_validated():
    assert PoseTracker(ROBOTS).update([Detection(99, 0, 0, 0, 1.0)]) == {"unknown": 1}
    never_seen = PoseTracker(ROBOTS).poses(1.0)["a0/r0"]
    assert never_seen.status == LOST and math.isnan(never_seen.x)
    with pytest.raises(ValueError, match="same robot"):
        PoseTracker({1: "r", 2: "r"})
    with pytest.raises(ValueError, match="at least one"):
        PoseTracker({})
    with pytest.raises(ValueError, match="non-finite"):
        PoseTracker({0: "r"}).update([Detection(0, math.nan, 0, 0, 1.0)])
    with pytest.raises(ValueError, match="gate_probability"):
        TrackerParams(gate_probability=1.0)
    with pytest.raises(ValueError, match="coast_after_s"):
        TrackerParams(coast_after_s=1.0, max_coast_s=0.5)
    assert TrackerParams().gate == pytest.approx(16.266, abs=1e-3)
    assert wrap(math.pi) == math.pi and wrap(-math.pi) == math.pi and wrap(3 * math.pi / 2) == -math.pi / 2


# ---- the simulated camera ---------------------------------------------------------------------

def test_camera_is_seeded_and_models_rate_latency_and_dropouts():
    params = CameraParams(frame_rate=20.0, dropout_probability=0.2, latency_s=0.08, outlier_probability=0.0)

    def record(seed):
        camera, frames = OverheadCamera([0, 1], params, seed=seed), []
        for k in range(2000):                            # 10 s in 5 ms steps
            t = k * 0.005
            frames += camera.step(t, [(0.3, 0.3, 0.0), (0.6, 0.6, 1.0)])
        return frames

    frames = record(5)
    assert [(f.t, f.detections) for f in frames] == [(f.t, f.detections) for f in record(5)]
    assert [f.detections for f in frames] != [f.detections for f in record(6)]
    assert len(frames) == pytest.approx(200, abs=2)                       # 20 fps for 10 s
    assert np.allclose(np.diff([f.t for f in frames]), 0.05, atol=0.0051)
    assert all(abs(f.delivered_at - f.t - 0.08) < 1e-12 for f in frames)
    seen = sum(len(f.detections) for f in frames) / (2 * len(frames))
    assert seen == pytest.approx(0.8, abs=0.05)
    xs = np.array([d.x for f in frames for d in f.detections if d.marker_id == 0])
    assert np.std(xs) == pytest.approx(0.002, rel=0.15) and abs(np.mean(xs) - 0.3) < 0.0005


# ---- the detection frame codec -----------------------------------------------------------------

def test_detection_frame_bytes_match_the_documented_example():
    data = encode_frame(7, 12.5, [(3, 0.5, 0.25, -1.5)])
    assert data.hex(" ") == ("45 54 01 01 07 00 00 00 00 00 00 00 00 00 29 40 "
                             "03 00 00 00 00 3f 00 00 80 3e 00 00 c0 bf")
    assert decode_frame(data).detections == (Detection(3, 0.5, 0.25, -1.5, 12.5),)
    assert HEADER.size == 16 and RECORD.size == 14


f32 = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, width=32)
detection_tuples = st.tuples(st.integers(0, 0xFFFF), f32, f32, f32)


@settings(max_examples=200, deadline=None)
@given(seq=st.integers(0, 2 ** 32 - 1), t=st.floats(-1e9, 1e9, allow_nan=False),
       markers=st.lists(detection_tuples, max_size=40))
def test_frames_round_trip(seq, t, markers):
    frame = decode_frame(encode_frame(seq, t, markers))
    assert frame.seq == seq and frame.t == t
    assert [(d.marker_id, d.x, d.y, d.heading) for d in frame.detections] == markers   # f32 values are exact
    assert all(d.t == t for d in frame.detections)


# half plain noise, half noise behind a valid magic and version (so the later checks are reached too)
frame_like = st.builds(lambda n, rest: b"ET\x01" + bytes([n]) + rest, st.integers(0, 255), st.binary(max_size=120))


@settings(max_examples=500, deadline=None)
@given(st.one_of(st.binary(max_size=120), frame_like))
def test_arbitrary_bytes_decode_or_raise_a_detection_error(data):
    try:
        frame = decode_frame(data)
    except DetectionError as exc:
        assert str(exc)
    else:
        assert len(data) == HEADER.size + RECORD.size * len(frame.detections)


@settings(max_examples=200, deadline=None)
@given(markers=st.lists(detection_tuples, max_size=10), cut=st.integers(1, 200),
       extra=st.binary(min_size=1, max_size=30))
def test_truncated_or_padded_frames_are_refused(markers, cut, extra):
    data = encode_frame(1, 2.0, markers)
    with pytest.raises(DetectionError, match="bytes"):
        decode_frame(data[:max(0, len(data) - cut)])
    with pytest.raises(DetectionError, match="bytes"):
        decode_frame(data + extra)


@settings(max_examples=100, deadline=None)
@given(markers=st.lists(detection_tuples, min_size=1, max_size=5), which=st.integers(0, 4), field=st.integers(0, 3),
       bad=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_values_are_refused(markers, which, field, bad):
    data = bytearray(encode_frame(1, 2.0, markers))
    which %= len(markers)
    if field == 0:
        struct.pack_into("<d", data, 8, bad)                                  # the capture time
    else:
        struct.pack_into("<f", data, HEADER.size + which * RECORD.size + 2 + 4 * (field - 1), bad)
    with pytest.raises(DetectionError, match="finite"):
        decode_frame(bytes(data))


def test_malformed_headers_and_unencodable_frames_give_clear_errors():
    good = encode_frame(1, 2.0, [(0, 0.1, 0.2, 0.3)])
    with pytest.raises(DetectionError, match="magic"):
        decode_frame(b"EP" + good[2:])
    with pytest.raises(DetectionError, match="version 2"):
        decode_frame(good[:2] + b"\x02" + good[3:])
    with pytest.raises(DetectionError, match="shorter than the 16-byte header"):
        decode_frame(good[:10])
    with pytest.raises(DetectionError, match="marker id"):
        encode_frame(1, 2.0, [(70000, 0, 0, 0)])
    with pytest.raises(DetectionError, match="finite"):
        encode_frame(1, 2.0, [(1, math.nan, 0, 0)])
    with pytest.raises(DetectionError, match="at most 255"):
        encode_frame(1, 2.0, [(1, 0, 0, 0)] * 256)


# ---- ArUco calibration (no camera, no OpenCV needed) -------------------------------------------

def project(h, points):
    p = np.c_[np.asarray(points, float), np.ones(len(points))] @ h.T
    return p[:, :2] / p[:, 2:3]


def test_homography_maps_the_lab_corners_and_inverts_a_perspective_view():
    corners = [[112, 64], [1808, 70], [1801, 1490], [106, 1484]]               # hw_configs/example_lab
    h = aruco_tracker.homography(corners, (1.2, 1.0))
    assert np.allclose(aruco_tracker.to_arena(h, corners), [[0, 1.0], [1.2, 1.0], [1.2, 0], [0, 0]], atol=1e-9)
    # a tilted camera: a known projective map metres -> pixels, with y flipped as in an image
    camera = np.array([[1400.0, 80.0, 150.0], [40.0, -1350.0, 1500.0], [0.05, 0.12, 1.0]])
    arena = [[0, 1.0], [1.2, 1.0], [1.2, 0], [0, 0]]
    h = aruco_tracker.homography(project(camera, arena), (1.2, 1.0))
    points = np.random.default_rng(0).uniform([0, 0], [1.2, 1.0], (50, 2))
    assert np.max(np.abs(aruco_tracker.to_arena(h, project(camera, points)) - points)) < 1e-9
    # a marker (70 mm square) at (0.4, 0.7) facing 30 degrees: top edge towards the front
    x, y, heading = 0.4, 0.7, math.radians(30)
    c, s = math.cos(heading), math.sin(heading)
    local = [(0.035, 0.035), (0.035, -0.035), (-0.035, -0.035), (-0.035, 0.035)]   # TL, TR, BR, BL seen from above
    marker = [(x + c * a - s * b, y + s * a + c * b) for a, b in local]
    pose = aruco_tracker.marker_pose(h, project(camera, marker))
    assert np.allclose(pose, (x, y, heading), atol=1e-9)


def test_homography_refuses_bad_corners():
    with pytest.raises(ValueError, match="4 finite"):
        aruco_tracker.homography([[0, 0], [1, 0], [1, 1]], (1, 1))
    with pytest.raises(ValueError, match="degenerate"):
        aruco_tracker.homography([[0, 0], [1, 0], [2, 0], [3, 0]], (1, 1))


def test_aruco_tracker_without_opencv_says_how_to_install_it(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "cv2", None)              # import cv2 -> ImportError
    assert aruco_tracker.main(["--arena", "a0", "--lab", "hw_configs/example_lab/lab.toml"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install .[camera]" in err


# ---- the tracker node over Zenoh (loopback, explicit ports, multicast scouting off) -----------------

REPO = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


@pytest.fixture
def bus():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    test_side = zenoh.open(session_config(listen=[endpoint]))
    node_side = zenoh.open(session_config(connect=[endpoint]))
    try:
        yield test_side, node_side
    finally:
        node_side.close()
        test_side.close()


def straight_truth(t):
    return np.array([[0.2 + 0.1 * t, 0.3, 0.0], [0.9, 0.2 + 0.05 * t, math.pi / 2]])


def publish_frames(session, arena, n, camera, pace_s=0.004, malformed_at=None, wait_s=10.0):
    pub = session.declare_publisher(detections_key(arena))
    assert wait_for(lambda: pub.matching_status.matching, wait_s), "the tracker node never subscribed"
    truths = {}
    for k in range(n):
        t = k / FPS
        truths[round(t, 6)] = straight_truth(t)
        camera.capture(t, truths[round(t, 6)])
        for frame in camera.deliver(t + 1.0):
            pub.put(encode_frame(frame.seq, frame.t, frame.detections))
        if k == malformed_at:
            pub.put(b"EP\x01\x03 not a detection frame")
        time.sleep(pace_s)
    pub.undeclare()
    return truths


def test_tracker_node_publishes_filtered_poses_and_status_over_zenoh(bus):
    test_side, node_side = bus
    node = TrackerNode(node_side, "a0", {3: "a0/r0", 7: "r1"}, TrackerParams(coast_after_s=0.1, max_coast_s=0.5))
    received = {"a0/r0": [], "r1": []}
    status = {"a0/r0": [], "r1": []}
    subs = [test_side.declare_subscriber(f"epuck/a0/{r.split('/')[-1]}/pose",
                                         lambda s, r=r: received[r].append(s.payload.to_bytes())) for r in received]
    subs += [test_side.declare_subscriber(f"epuck/a0/{r.split('/')[-1]}/tracking",
                                          lambda s, r=r: status[r].append(json.loads(s.payload.to_string())))
             for r in status]
    stop = threading.Event()
    thread = threading.Thread(target=node.run, args=(stop,), kwargs={"poll_s": 0.01}, daemon=True)
    thread.start()
    try:
        camera = OverheadCamera([3, 7], CameraParams(outlier_probability=0.0, dropout_probability=0.05), seed=8)
        truths = publish_frames(test_side, "a0", 120, camera, malformed_at=50)
        assert wait_for(lambda: node.frames == 120 and len(received["r1"]) >= 115, 10.0)
        for i, robot in enumerate(received):
            decoded = [messages.decode(data, expect=messages.POSE) for data in received[robot]]
            assert [m.seq for m in decoded] == list(range(len(decoded)))
            assert all(b.t > a.t for a, b in itertools.pairwise(decoded))
            errs = [math.hypot(m.values[0] - truths[round(m.t, 6)][i, 0], m.values[1] - truths[round(m.t, 6)][i, 1])
                    for m in decoded]
            assert rmse(errs) < 3e-3 and max(errs) < 8e-3
        assert node.malformed == 1
        # the camera has gone quiet: coasting, then lost (after max_coast_s of wall time)
        assert wait_for(lambda: all(s and s[-1]["status"] == LOST for s in status.values()), 10.0)
        for robot, history in status.items():
            kinds = [s["status"] for s in history]
            changes = [k for j, k in enumerate(kinds) if j == 0 or k != kinds[j - 1]]
            assert changes[-3:] == [TRACKING, COASTING, LOST], kinds
            assert history[-1]["accepted"] > 100 and history[-1]["robot"] == robot
    finally:
        stop.set()
        thread.join(timeout=5)
        node.close()
        for sub in subs:
            sub.undeclare()


def test_tracker_node_command_line_runs_over_loopback_and_stops_on_ctrl_c():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = zenoh.open(session_config(listen=[endpoint]))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "firmware_bridge.tracker_node", "--arena", "a0",
                             "--connect", endpoint, "--markers", "3=a0/r0,7=a0/r1", "--duration", "60"],
                            cwd=REPO, env=env, stderr=subprocess.PIPE, text=True)
    received = []
    try:
        sub = session.declare_subscriber("epuck/a0/r1/pose", lambda s: received.append(s.payload.to_bytes()))
        camera = OverheadCamera([3, 7], CameraParams(outlier_probability=0.0), seed=9)
        publish_frames(session, "a0", 60, camera, wait_s=30.0)     # the node's start-up (imports) under load
        assert wait_for(lambda: len(received) >= 55, 10.0)
        last = messages.decode(received[-1], expect=messages.POSE)
        assert math.hypot(last.values[0] - 0.9, last.values[1] - straight_truth(last.t)[1, 1]) < 8e-3
        sub.undeclare()
    finally:
        session.close()
        proc.send_signal(signal.SIGINT)              # a clean stop on Ctrl-C (--duration is only a backstop)
        try:
            _, err = proc.communicate(timeout=15)
        finally:
            proc.kill()
    assert proc.returncode == 0, err
    assert "stopped after 60 frames (0 malformed)" in err


def test_tracker_node_command_line_errors_are_one_clear_line(capsys):
    assert tracker_node.main(["--arena", "a0", "--markers", "zero=a0/r0"]) == 2
    assert "'zero=a0/r0' is not MARKER_ID=ROBOT" in capsys.readouterr().err
    assert tracker_node.main(["--arena", "a0"]) == 2
    assert "give --markers" in capsys.readouterr().err
    assert tracker_node.main(["--arena", "a0", "--markers", "1=r", "--max-coast", "-1"]) == 2
    assert "max_coast_s" in capsys.readouterr().err
    assert tracker_node.parse_markers("0=a0/r0, 1=r1") == {0: "a0/r0", 1: "r1"}
