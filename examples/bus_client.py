"""A standalone client of the e-puck bus, written from docs/bus.md alone: it imports zenoh, numpy and
the standard library, nothing of the toolkit.

It plays the experiment of a one-pair lockstep run against real nodes and checks what the
specification promises: liveliness, sensing, lockstep stepping, events, brain get/set, refusals
(error replies) and hold/release. Start the nodes first (a hub or router must listen on ENDPOINT):

    python -m chains node world --connect ENDPOINT --seeds 0
    python -m chains node controller --connect ENDPOINT --robot a0/r0
    python -m chains node controller --connect ENDPOINT --robot a0/r1
    python -m chains node observer --connect ENDPOINT
    python examples/bus_client.py --connect ENDPOINT --ticks 50

It prints one JSON object of what it saw and exits 0, or prints ``FAILED: <check>`` and exits 1.
With ``--stop`` it ends by stopping the controllers and the observer (``stop`` command) and
checks that their liveliness tokens vanish.
"""
from __future__ import annotations

import argparse
import io
import json
import sys
import time
import zipfile

import numpy as np
import zenoh

# ---- messages, version 1 (docs/bus.md "Messages"): 16-byte header + body, little-endian, packed ----
HEADER = [("magic", "S2"), ("version", "<u1"), ("type", "<u1"), ("seq", "<u4"), ("t", "<f8")]
IR, WHEELS, POSE, DA, EVENT = 1, 2, 3, 4, 5
BODIES = {
    IR: [("ps", "<u2", (8,))],
    WHEELS: [("left", "<i2"), ("right", "<i2")],
    POSE: [("x", "<f8"), ("y", "<f8"), ("heading", "<f8")],
    DA: [("da", "<f8")],
    EVENT: [("response", "<u1")],
}
RECORDS = {kind: np.dtype(HEADER + body) for kind, body in BODIES.items()}   # numpy packs these: no padding
RESPONSES = {1: "R", 2: "L", 3: "N"}
STEP = np.dtype([("tick", "<u4"), ("dt", "<f8")])


class Failed(Exception):
    pass


def check(ok: bool, what: str) -> None:
    if not ok:
        raise Failed(what)


def encode(kind: int, seq: int, t: float, *fields) -> bytes:
    """One message: ``fields`` are the body's fields (IR: one array of 8 counts)."""
    record = np.zeros(1, RECORDS[kind])
    record[0] = (b"EP", 1, kind, seq, t, *fields)
    return record.tobytes()


def decode(data: bytes, kind: int) -> np.ndarray:
    """Records of ``kind`` concatenated in ``data``, every one checked (magic, version, type, length)."""
    size = RECORDS[kind].itemsize
    if len(data) % size:
        raise ValueError(f"{len(data)} bytes is not a whole number of {size}-byte messages")
    records = np.frombuffer(data, RECORDS[kind])
    if not (np.all(records["magic"] == b"EP") and np.all(records["version"] == 1) and np.all(records["type"] == kind)):
        raise ValueError("bad magic, version or type")
    return records


# ---- queries: an ok reply carries the answer; a refusal is an error reply with a JSON body ----
class Refused(Exception):
    def __init__(self, code: str, message: str, encoding: str):
        super().__init__(f"{code}: {message}")
        self.code, self.message, self.encoding = code, message, encoding


def query(session, key: str, payload: bytes | None = None, timeout: float = 20.0) -> bytes:
    deadline = time.monotonic() + timeout
    while True:
        replies = list(session.get(key, payload=payload, timeout=max(0.1, deadline - time.monotonic())))
        if replies:
            break
        check(time.monotonic() < deadline, f"an answer on {key}")
        time.sleep(0.05)                              # no route yet: ask again
    reply = replies[0]
    if reply.ok is not None:
        return reply.ok.payload.to_bytes()
    body = json.loads(reply.err.payload.to_string())   # a refusal of ours: never an ok reply with ok=false
    raise Refused(body["error"], body["message"], str(reply.err.encoding))


def query_json(session, key: str, command: dict) -> dict:
    return json.loads(query(session, key, json.dumps(command).encode()))


def refusal(session, key: str, payload: bytes | None) -> Refused:
    try:
        query(session, key, payload)
    except Refused as exc:
        check(exc.encoding == "application/json", f"the error reply on {key} is application/json")
        return exc
    raise Failed(f"{key} refused {payload[:40]!r}")


def alive(session) -> set:
    return {str(r.ok.key_expr) for r in session.liveliness().get("epuck/alive/**", timeout=2.0) if r.ok is not None}


def wait_alive(session, keys, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not set(keys) <= alive(session):
        check(time.monotonic() < deadline, f"liveliness tokens {sorted(set(keys) - alive(session))}")
        time.sleep(0.1)


def open_session(endpoints) -> zenoh.Session:
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps(list(endpoints)))
    config.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(config)


def manifest_and_ticks(archive: bytes) -> tuple[dict, int]:
    with zipfile.ZipFile(io.BytesIO(archive)) as zf:
        manifest = json.loads(zf.read("manifest.json"))
        ticks = np.load(io.BytesIO(zf.read("ticks.npy")), allow_pickle=False)
    return manifest, int(ticks[0])


# ---- the run ---------------------------------------------------------------------------------
def run(session, ticks: int, stop: bool) -> dict:
    seen: dict = {}
    r0, r1 = "epuck/a0/r0", "epuck/a0/r1"
    wait_alive(session, ["epuck/alive/world/world", "epuck/alive/observer/observer",
                         "epuck/alive/robot/a0/r0", "epuck/alive/robot/a0/r1",
                         "epuck/alive/controller/a0/r0", "epuck/alive/controller/a0/r1"])
    robots = json.loads(query(session, "epuck/node/world/robots"))
    check(robots["prefixes"] == [r0, r1] and robots["ids"] == ["a0/r0", "a0/r1"], "robots: ids and prefixes")
    seen["robots"] = robots

    # sensing: one IR and one POSE message per robot, in the order of ids
    ir = decode(query(session, "epuck/node/world/ir"), IR)
    check(len(ir) == 2 and ir["ps"].min() >= 0 and ir["ps"].max() <= 4095, "ir: 2 messages of counts 0..4095")
    poses = decode(query(session, "epuck/node/world/poses"), POSE)
    check(len(poses) == 2 and np.isfinite(poses["x"]).all(), "poses: 2 finite poses")

    # a learner and a rule-based expert ("L"), judged as one pair by the observer
    check(query_json(session, f"{r0}/control", {"op": "configure", "kind": "learner", "seed": 5})
          == {"ok": True, "kind": "learner"}, "configure r0")
    check(query_json(session, f"{r1}/control", {"op": "configure", "kind": "L", "seed": 6})["ok"], "configure r1")
    check(query_json(session, "epuck/node/observer/control", {"op": "configure", "pairs": [[r0, r1]]})
          == {"ok": True, "pairs": 1}, "configure the observer")
    check(query(session, "epuck/node/world/reset", json.dumps({"place": [[0, 0.95, 1.0, 0.0], [1, 1.05, 1.0, np.pi]],
                                                                "stop": True}).encode()) == b'{"ok": true}', "reset")

    heard = {"wheels": [], "event": [], "da": []}

    def listener(topic, kind):
        return lambda sample: heard[topic].append((str(sample.key_expr), decode(sample.payload.to_bytes(), kind)[0]))
    subscribers = [session.declare_subscriber(f"epuck/a0/*/{topic}", listener(topic, kind))
                   for topic, kind in (("wheels", WHEELS), ("event", EVENT), ("da", DA))]

    # lockstep: step k -> IR k -> (DA k) -> WHEELS k -> advance -> POSE k + 1 in the reply
    for k in range(ticks):
        step = np.array([(k, 0.1)], STEP).tobytes()
        after = decode(query(session, "epuck/node/world/step", step), POSE)
        check(len(after) == 2 and (after["seq"] == k + 1).all(), f"step {k}: POSE k + 1 of both robots")
    t_end = float(after["t"][0])
    check(abs(t_end - ticks * 0.1) < 1e-9, "the clock advanced 0.1 s per step")
    time.sleep(0.2)                                    # the last publications reach this subscriber
    for sub in subscribers:
        sub.undeclare()
    wheel_seqs = sorted(int(rec["seq"]) for key, rec in heard["wheels"] if key == f"{r0}/wheels")
    check(wheel_seqs == list(range(ticks)), "one WHEELS message per tick from r0's controller")
    da_seqs = sorted({int(rec["seq"]) for _, rec in heard["da"]})
    check(da_seqs == list(range(1, ticks + 1)), "one DA message per judged tick (1 .. ticks), zero included")

    status = [query_json(session, f"{p}/control", {"op": "status"}) for p in (r0, r1)]
    check(all(s["ok"] and s["ticks"] == ticks and s["state"] == "running" for s in status), "status: ticks == steps")
    seen.update(status=status, t=t_end, events={})
    for p in (r0, r1):
        events = query_json(session, f"{p}/control", {"op": "events", "clear": True})["events"]
        published = sorted((int(rec["seq"]), RESPONSES[int(rec["response"])]) for key, rec in heard["event"]
                           if key == f"{p}/event")
        check(sorted((seq, letter) for seq, letter, _ in events) == published, f"{p}: events reply == EVENT messages")
        seen["events"][p] = "".join(letter for _, letter, _ in events)
    check("L" in seen["events"][r1], "the L expert facing its partner responded L")

    # brain get/set: the archive, set back unchanged; a bad archive refused, the brain untouched
    archive = query(session, f"{r0}/brain")
    manifest, age = manifest_and_ticks(archive)
    check(manifest["format"] == "epuck-ctrnn-neural-state" and manifest["version"] == 1, "brain get: an archive")
    check(age == ticks, "the state's age is the ticks stepped")
    check(json.loads(query(session, f"{r0}/brain", archive)) == {"ok": True, "ticks": age}, "brain set")
    bad = refusal(session, f"{r0}/brain", b"PK\x03\x04 not an archive")
    check(bad.code == "invalid_state", "a bad archive is invalid_state")
    check(query(session, f"{r0}/brain") == archive, "a refused set leaves the brain byte-identical")
    check(refusal(session, f"{r1}/brain", None).code == "no_neural_state", "an expert has no neural state")

    # refusals: one format, a code per kind
    codes = {
        "unknown_op": refusal(session, f"{r0}/control", b'{"op": "fly"}').code,
        "invalid_request": refusal(session, "epuck/node/world/step", b"\x00\x01\x02").code,
        "malformed_message": refusal(session, "epuck/node/world/wheels", b"XX" + encode(WHEELS, 0, 0.0, 0, 0)[2:]
                                     + encode(WHEELS, 0, 0.0, 0, 0)).code,
        "observer unknown_op": refusal(session, "epuck/node/observer/control", b'{"op": "dance"}').code,
        "not a JSON object": refusal(session, f"{r0}/control", b"[1, 2]").code,
    }
    check(codes == {"unknown_op": "unknown_op", "invalid_request": "invalid_request",
                    "malformed_message": "malformed_message", "observer unknown_op": "unknown_op",
                    "not a JSON object": "invalid_request"}, f"error codes {codes}")
    seen["refusals"] = codes

    # a malformed IR message is dropped (counted), never ticked
    wrong_version = bytearray(encode(IR, ticks, t_end, np.full(8, 67)))
    wrong_version[2] = 2
    session.put(f"{r0}/ir", bytes(wrong_version))
    time.sleep(0.3)
    after_bad = query_json(session, f"{r0}/control", {"op": "status"})
    check(after_bad["dropped"] == status[0]["dropped"] + 1 and after_bad["ticks"] == ticks, "malformed IR dropped")

    # hold and release
    check(query_json(session, f"{r0}/control", {"op": "hold"}) == {"ok": True, "held": True}, "hold")
    check(query_json(session, f"{r0}/control", {"op": "status"})["state"] == "held", "status held")
    check(query_json(session, f"{r0}/control", {"op": "hold", "hold": False})["held"] is False, "release")
    check(query_json(session, f"{r0}/control", {"op": "status"})["state"] == "running", "status running")

    if stop:                                            # liveliness: a stopped node's token vanishes
        gone = []
        watcher = session.liveliness().declare_subscriber(
            "epuck/alive/**", lambda s: gone.append(str(s.key_expr)) if s.kind == zenoh.SampleKind.DELETE else None)
        for key in (f"{r0}/control", f"{r1}/control", "epuck/node/observer/control"):
            check(query_json(session, key, {"op": "stop"}) == {"ok": True}, f"stop via {key}")
        expected = {"epuck/alive/controller/a0/r0", "epuck/alive/controller/a0/r1", "epuck/alive/observer/observer"}
        deadline = time.monotonic() + 10
        while not expected <= set(gone) and time.monotonic() < deadline:
            time.sleep(0.05)
        watcher.undeclare()
        check(expected <= set(gone), f"tokens of stopped nodes vanish (saw {sorted(gone)})")
        seen["vanished"] = sorted(expected)
    return seen


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", action="append", required=True, help="Zenoh endpoint, e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--ticks", type=int, default=50, help="lockstep ticks to step (default 50)")
    parser.add_argument("--stop", action="store_true", help="stop the controllers and the observer at the end")
    args = parser.parse_args(argv)
    with open_session(args.connect) as session:
        try:
            seen = run(session, args.ticks, args.stop)
        except (Failed, Refused, ValueError, KeyError) as exc:
            print(f"FAILED: {exc}", flush=True)
            return 1
    print(json.dumps(seen), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
