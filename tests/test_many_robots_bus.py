"""The observer node with arenas of more than two robots: every pair judged, each robot's DA on its own key.

One peer session on a free loopback port (multicast scouting off) holds the node and the test's
publishers; the node's loop runs in a thread stopped here.
"""
from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")

from chains.bus_stack import free_endpoint  # noqa: E402
from chains.observer_node import ObserverNode, configured_arenas  # noqa: E402
from controller import messages as m  # noqa: E402
from controller.bus import request_json, session_config  # noqa: E402
from controller.topics import topic  # noqa: E402
from tests.test_observer import dance, fit, head_on  # noqa: E402

ROBOTS = [f"epuck/a0/r{i}" for i in range(4)]


def scene() -> np.ndarray:
    """(T, 4, 3): robots 0 and 2 crash head-on while robots 3 and 1 dance, 3 m away."""
    crash, circle = head_on(back_at=99), dance()
    n = min(len(crash), len(circle))
    out = np.zeros((n, 4, 3))
    out[:, 0], out[:, 2] = fit(crash, n)[:, 0], fit(crash, n)[:, 1]
    out[:, 3], out[:, 1] = fit(circle, n)[:, 0] + (3.0, 0, 0), fit(circle, n)[:, 1] + (3.0, 0, 0)
    return out


def test_an_arena_of_four_gets_every_pair_judged_and_per_robot_da():
    poses = scene()
    endpoint = free_endpoint()
    with zenoh.open(session_config(mode="peer", listen=[endpoint])) as session:
        node = ObserverNode(session, "obs4")
        stop = threading.Event()
        loop = threading.Thread(target=node.run, args=(stop.is_set,), daemon=True)
        loop.start()
        received = {r: {} for r in ROBOTS}
        lock = threading.Lock()

        def on_da(robot, sample):
            msg = m.decode(sample.payload.to_bytes(), expect=m.DA)
            with lock:
                received[robot][msg.seq] = msg.values[0]
        subs = [session.declare_subscriber(topic(r, "da"), lambda s, r=r: on_da(r, s)) for r in ROBOTS]
        pubs = [session.declare_publisher(topic(r, "pose")) for r in ROBOTS]
        try:
            reply = request_json(session, "epuck/node/obs4/control", {"op": "configure", "arenas": [ROBOTS]}, 5)
            assert reply == {"ok": True, "arenas": 1, "pairs": 6}
            time.sleep(0.3)                                   # let the subscriptions meet
            for s, frame in enumerate(poses, start=1):
                for pub, pose in zip(pubs, frame):
                    pub.put(m.encode(m.POSE, s, round(s * 0.1, 6), pose.tolist()))
            outcomes = request_json(session, "epuck/node/obs4/control",
                                    {"op": "outcomes", "after": len(poses)}, 10)["outcomes"]
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline and min(len(v) for v in received.values()) < len(poses):
                time.sleep(0.05)
        finally:
            for x in subs + pubs:
                x.undeclare()
            stop.set()
            loop.join(timeout=5)
            node.close()
    pairs = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
    assert sorted((pairs[k], kind, da) for _, k, kind, da, _ in outcomes) == [((0, 2), "crash", -0.5),
                                                                               ((1, 3), "dance", 1.0)]
    da = {r: [received[r].get(s) for s in range(1, len(poses) + 1)] for r in ROBOTS}
    assert all(None not in v for v in da.values())            # lockstep: one DA message per robot per tick
    assert [sorted(x for x in da[r] if x) for r in ROBOTS] == [[-0.5], [1.0], [-0.5], [1.0]]


@pytest.mark.parametrize("cmd, message", [
    ({"arenas": [["a", "b"]], "pairs": [["a", "b"]]}, "either 'arenas'"),
    ({}, "either 'arenas'"),
    ({"pairs": [["a", "b", "c"]]}, r"pairs must be a non-empty list of \[robot prefix, robot prefix\]"),
    ({"arenas": [["a", "b", "c"], ["d", "e"]]}, r"same number \(>= 2\).*\[2, 3\]"),
    ({"arenas": [["a"]]}, r"same number \(>= 2\)"),
    ({"arenas": [["a", "b"], ["b", "c"]]}, "appear once"),
    ({"arenas": "ab"}, "non-empty list of lists"),
])
def test_bad_arenas_are_refused_with_one_line(cmd, message):
    with pytest.raises(ValueError, match=message):
        configured_arenas(json.loads(json.dumps(cmd)))
    assert configured_arenas({"pairs": [["a", "b"], ["c", "d"]]}) == [("a", "b"), ("c", "d")]
