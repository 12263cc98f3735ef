"""The bus specification (docs/bus.md) holds: its machine-readable description equals the packers, and a
client written from the docs alone (examples/bus_client.py: zenoh + numpy) works against real nodes.

The nodes are `python -m chains node ...` processes, clients of a hub session opened here on a free
loopback port with multicast scouting off; every process started here is stopped here.
"""
from __future__ import annotations

import ast
import importlib.util
import json
import os
import re
import struct
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")

from chains import observer_node  # noqa: E402
from chains.bus_stack import free_endpoint  # noqa: E402
from controller.bus import controller_node, remote, topics  # noqa: E402
from controller.bus import messages as m  # noqa: E402
from chains.observer_node import ObserverNode  # noqa: E402
from controller.backend import Backend  # noqa: E402
from controller.bus.session import ERROR_CODES, error_of, first_reply, reply_exception, request, session_config  # noqa: E402
from controller.bus.remote import RobotNode  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
CLIENT = ROOT / "examples" / "bus_client.py"
D = m.description()


def _struct(fields) -> str:
    """The struct format of a field list of the description, one letter per value ("2h" is "hh")."""
    return "".join(D["types"][f["type"]]["struct"] * f.get("count", 1) for f in fields)


def _canon(fmt: str) -> str:
    return re.sub(r"(\d+)([a-zA-Z])", lambda g: g[0] if g[2] == "s" else g[2] * int(g[1]), fmt)


def _client():
    spec = importlib.util.spec_from_file_location("bus_client", CLIENT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_description_is_the_packers_byte_for_byte():
    assert (D["format"], D["version"], D["endianness"]) == ("epuck-bus-description", 1, "little")
    header = D["header"]
    assert "<" + _struct(header["fields"]) == _canon(m.HEADER.format) and header["size"] == m.HEADER.size
    assert [f.get("value") for f in header["fields"][:2]] == [m.MAGIC.decode(), m.VERSION]
    for f, size in ((t, D["types"][t]["size"]) for t in D["types"]):
        assert struct.calcsize("<" + D["types"][f]["struct"]) == size == np.dtype(D["types"][f]["numpy"]).itemsize
    assert {spec["type"]: name.lower() for name, spec in D["messages"].items()} == m.NAMES
    rng = np.random.default_rng(0)
    for name, spec in D["messages"].items():
        kind = spec["type"]
        body = "<" + _struct(spec["fields"])
        assert body == _canon(m.BODIES[kind].format) and struct.calcsize(body) == spec["body_size"]
        assert spec["key"] == f"epuck/<arena>/<robot>/{m.NAMES[kind]}"
        count = sum(f.get("count", 1) for f in spec["fields"])
        low = -1000 if body[-1] == "h" else 0                # signed fields get negative values
        values = (rng.integers(low, 250, count) if body[-1] in "BHhI" else rng.normal(size=count)).tolist()
        seq, t = int(rng.integers(0, 2**32)), float(rng.normal())
        by_description = struct.pack("<" + _struct(header["fields"]) + body[1:], b"EP", 1, kind, seq, t, *values)
        assert by_description == m.encode(kind, seq, t, values)
        assert m.decode(by_description).values == tuple(values)
    ex = D["example"]
    assert m.encode(getattr(m, ex["message"]), ex["seq"], ex["t"], ex["values"]).hex() == ex["hex"]


def test_the_description_names_every_service_op_topic_role_and_error_code():
    services = D["node_services"]
    binary = D["binary_requests"]
    assert set(services) - {"key", "default_node_names"} == set(remote.SERVICES)
    assert "<" + _struct(binary["step"]["fields"]) == _canon(remote.STEP.format) and binary["step"]["size"] == remote.STEP.size
    assert "<" + _struct(binary["clock"]["fields"]) == _canon(remote.CLOCK.format)
    assert "<" + _struct(binary["place"]["fields"][:1]) == _canon(remote.PLACE_INDEX.format)
    assert binary["place"]["size"] == remote.PLACE_INDEX.size + m.HEADER.size + m.BODIES[m.POSE].size
    assert set(D["controller_ops"]) == set(controller_node.OPS)
    assert set(D["observer_ops"]) - {"key", "errors"} == set(observer_node.OPS)
    assert set(D["robot_topics"]) == set(topics.ROBOT_TOPICS)
    assert D["liveliness"]["roles"] == list(topics.ROLES)
    assert set(ERROR_CODES) == set(D["replies"]["error"]["codes"])
    named = [c for part in (D["robot_topics"], services) for s in part.values() if isinstance(s, dict)
             for c in s.get("errors", [])] + D["observer_ops"]["errors"]
    assert set(named) <= set(ERROR_CODES)


def test_the_docs_ship_the_package_description_and_name_it():
    assert (ROOT / "docs" / "bus-messages.json").read_bytes() == (ROOT / "controller" / "bus" / "messages.json").read_bytes()
    doc = (ROOT / "docs" / "bus.md").read_text()
    for name in ("controller/bus/messages.json", "docs/bus-messages.json", "examples/bus_client.py"):
        assert name in doc
    for code in ERROR_CODES:
        assert f"`{code}`" in doc, code


def test_the_client_imports_only_zenoh_numpy_and_the_standard_library_and_matches_the_description():
    tree = ast.parse(CLIENT.read_text())
    imported = {alias.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert imported - set(sys.stdlib_module_names) == {"zenoh", "numpy"}
    client = _client()
    for name, spec in D["messages"].items():
        record = client.RECORDS[spec["type"]]
        assert record.itemsize == D["header"]["size"] + spec["body_size"]
        assert client.encode(spec["type"], 3, 1.5, *([np.arange(8)] if name == "IR" else [1] * len(spec["fields"]))) \
            == m.encode(spec["type"], 3, 1.5, list(range(8)) if name == "IR" else [1] * len(spec["fields"]))


class _Query:
    """What reply_exception is handed: records the error reply it makes."""

    def reply_err(self, payload, encoding=None):
        self.payload, self.encoding = payload, encoding


@pytest.mark.parametrize("exc, code", [(ValueError("x"), "invalid_request"), (KeyError("brain"), "invalid_request"),
                                       (m.MessageError("bad magic"), "malformed_message"),
                                       (RuntimeError("boom"), "internal")])
def test_an_exception_becomes_one_error_reply(exc, code):
    query = _Query()
    reply_exception(query, exc)
    body = json.loads(query.payload)
    assert body["ok"] is False and body["error"] == code and body["message"]
    assert str(query.encoding) == "application/json"

    class Err:
        payload = zenoh.ZBytes(query.payload)
    assert error_of(Err()) == (code, body["message"])


@pytest.fixture
def nodes():
    """A hub and world, two controller and observer node processes, clients of it; stopped at the end."""
    endpoint = free_endpoint()
    hub = zenoh.open(session_config(mode="peer", listen=[endpoint]))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "chains", "node"]
    specs = [["world", "--seeds", "0"], ["controller", "--robot", "a0/r0"], ["controller", "--robot", "a0/r1"],
             ["observer"]]
    procs = [subprocess.Popen(cmd + spec + ["--connect", endpoint], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE) for spec in specs]
    try:
        yield endpoint, env, procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)
            p.stdout.close()
            p.stderr.close()
        hub.close()


def test_the_standalone_client_interoperates_with_real_nodes(nodes):
    endpoint, env, procs = nodes
    done = subprocess.run([sys.executable, str(CLIENT), "--connect", endpoint, "--ticks", "40", "--stop"],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stdout + done.stderr[-3000:]
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert [s["ticks"] for s in seen["status"]] == [40, 40]
    assert seen["t"] == pytest.approx(4.0)
    assert seen["vanished"] == ["epuck/alive/controller/a0/r0", "epuck/alive/controller/a0/r1",
                                "epuck/alive/observer/observer"]
    for p in procs[1:]:                          # a stop command ends the node's process cleanly
        assert p.wait(timeout=20) == 0


class _FixedRobots(Backend):
    """Two robots without true poses or place (as real e-pucks): their refusals are not_supported."""

    name = "fixed"

    def __init__(self):
        self._t = 0.0

    robot_ids = property(lambda self: ("lab/p", "lab/q"))

    def read_proximity(self):
        return np.full((2, 8), 67, dtype=np.int32)

    def _apply_wheel_speeds(self, speeds):
        pass

    def time(self):
        return self._t

    def advance(self, dt):
        self._t += dt


def _refusal(session, key, payload=None):
    reply = first_reply(session, key, payload, timeout=10)
    assert reply is not None and reply.ok is None, key
    assert str(reply.err.encoding) == "application/json"
    return error_of(reply.err)


def test_step_timeout_not_supported_and_not_configured_are_error_replies_of_the_one_format():
    endpoint = free_endpoint()
    with zenoh.open(session_config(mode="peer", listen=[endpoint])) as session:
        node = RobotNode(session, _FixedRobots(), "fixed", step_timeout=0.3)
        observer = ObserverNode(session, "obs")
        stop = threading.Event()
        loop = threading.Thread(target=observer.run, args=(stop.is_set,), daemon=True)
        loop.start()
        try:
            assert _refusal(session, "epuck/node/fixed/poses")[0] == "not_supported"
            place = remote.PLACE_INDEX.pack(0) + m.encode(m.POSE, 0, 0.0, [0, 0, 0])
            assert _refusal(session, "epuck/node/fixed/place", place)[0] == "not_supported"
            code, message = _refusal(session, "epuck/node/fixed/step", remote.STEP.pack(4, 0.1))
            assert code == "step_timeout" and "tick 4" in message and "epuck/lab/p, epuck/lab/q" in message
            assert _refusal(session, "epuck/node/fixed/clock", b"\x00")[0] == "invalid_request"
            assert _refusal(session, "epuck/node/obs/control", b'{"op": "outcomes"}')[0] == "not_configured"
            with pytest.raises(remote.BusError, match="the observer is not configured yet") as refused:
                request(session, "epuck/node/obs/control", b'{"op": "reset"}', 5, remote.BusError)
            assert refused.value.code == "not_configured"
            assert _refusal(session, "epuck/node/obs/control", b'{"op": "configure", "pairs": []}')[0] \
                == "invalid_request"
        finally:
            stop.set()
            loop.join(timeout=5)
            observer.close()
            node.close()
