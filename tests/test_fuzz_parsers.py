"""Property-based fuzzing of every parser that reads bytes or text from outside the process.

Each parser, given arbitrary or mutated input, either returns a well-formed value or raises its one
documented error type (ProtocolError, MessageError, StateError, ConfigError), never anything else;
valid inputs round-trip. Explicit max_examples per test; in all 5,300 generated cases:

  protocol.py binary      parse_proximity 400, parse_steps 200, sercom v2 packet 300, parse_version 200
  ASCII replies           arbitrary bytes 500, near-valid lines 400, round trips 300
  controller/bus/messages.py  arbitrary bytes 500, mutated messages 400, round trips 400
  controller/state_io.py  arbitrary bytes 200, mutated archives 300, crafted manifests 200
  firmware_bridge/config  robot files 600, lab files 400
"""
import io
import json
import math
import struct
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller.bus import messages as m
from controller import state_io
from controller.brain import Brain
from controller.state import StateError
from firmware_bridge import protocol as p
from firmware_bridge.config import ConfigError, LabConfig, RobotConfig, load_lab, load_robot


def cases(n):
    return settings(max_examples=n, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def in_range(values):
    values = np.asarray(values)
    return values.shape == (8,) and values.min() >= 0 and values.max() <= 4095


def mutate(data: bytes, draw) -> bytes:
    """Flip, cut, insert or overwrite bytes of a valid input."""
    data = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["flip", "cut", "insert", "set"]))
        i = draw(st.integers(0, max(0, len(data) - 1)))
        if op == "flip" and data:
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "cut":
            del data[i:i + draw(st.integers(1, 64))]
        elif op == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=8))
        elif data:
            data[i] = draw(st.integers(0, 255))
    return bytes(data)


# ---- firmware_bridge/protocol.py, binary ------------------------------------------------------
@cases(400)
@given(st.binary(max_size=40))
def test_binary_proximity(reply):
    try:
        assert in_range(p.parse_proximity(reply))
    except p.ProtocolError:
        assert len(reply) != 16


@cases(200)
@given(st.binary(max_size=8))
def test_binary_steps(reply):
    try:
        left, right = p.parse_steps(reply)
        assert struct.pack("<2h", left, right) == reply
    except p.ProtocolError:
        assert len(reply) != 4


@cases(300)
@given(st.one_of(st.binary(max_size=120), st.binary(min_size=p.SENSORS_SIZE, max_size=p.SENSORS_SIZE)))
def test_sercom_v2_sensor_packet(reply):
    try:
        prox, steps = p.parse_sensors_proximity(reply), p.parse_sensors_steps(reply)
    except p.ProtocolError:
        assert len(reply) != p.SENSORS_SIZE
        return
    assert in_range(prox) and steps == struct.unpack_from("<2h", reply, p.SENSORS_STEPS_OFFSET)


@cases(200)
@given(st.lists(st.binary(max_size=60), max_size=4))
def test_version_lines(lines):
    try:
        version = p.parse_version(lines)
    except p.ProtocolError:
        assert not any(line.startswith(b"v,") for line in lines)
        return
    assert isinstance(version, str)


# ---- ASCII replies ----------------------------------------------------------------------------
def ascii_parsers(line):
    """Every ASCII reply parser on one line: each returns or raises ProtocolError."""
    results = {}
    for name, parse in [("N", p.parse_ascii_proximity), ("Q", p.parse_ascii_steps),
                        ("D", lambda x: p.parse_ascii_ack(x, "D")), ("K", lambda x: p.parse_ascii_calibration([x, x]))]:
        try:
            results[name] = parse(line)
        except p.ProtocolError:
            pass
    return results


@cases(500)
@given(st.binary(max_size=80))
def test_ascii_parsers_on_arbitrary_bytes(line):
    out = ascii_parsers(line)
    if "N" in out:
        assert in_range(out["N"])
    if "Q" in out:
        assert all(-32768 <= v <= 32767 for v in out["Q"])


near_valid = st.builds(
    lambda letter, fields, sep, end: (letter + "".join(sep + f for f in fields) + end).encode("latin-1"),
    st.sampled_from(["n", "q", "d", "k", "z", "N", "v", ""]),
    st.lists(st.one_of(st.integers(-70000, 70000).map(str), st.sampled_from(["", " 1", "x", "1.5", "-", "0x10"]),
                       st.text(st.characters(max_codepoint=255), max_size=4)), max_size=12),
    st.sampled_from([",", ", ", ";"]),
    st.sampled_from(["\r\n", "\n", "\r", "", "\r\n\r\n"]))


@cases(400)
@given(near_valid)
def test_ascii_parsers_on_near_valid_lines(line):
    out = ascii_parsers(line)
    if "N" in out:
        assert in_range(out["N"]) and line.startswith(b"n,") and line.endswith(b"\r\n")
    if "Q" in out:
        assert line.startswith(b"q,") and len(out["Q"]) == 2


@cases(300)
@given(st.lists(st.integers(-32768, 32767), min_size=8, max_size=8), st.integers(-32768, 32767),
       st.integers(-32768, 32767))
def test_ascii_round_trips(prox, left, right):
    line = ("n," + ",".join(map(str, prox)) + "\r\n").encode()
    assert p.parse_ascii_proximity(line).tolist() == np.clip(prox, 0, 4095).tolist()
    assert p.parse_ascii_steps(f"q,{left},{right}\r\n".encode()) == (left, right)
    assert p.ascii_request("D", left, right) == f"D,{left},{right}\r".encode()
    p.parse_ascii_ack(b"d\r\n", "D")


# ---- controller/bus/messages.py -------------------------------------------------------------------
def values_for(kind):
    return {
        m.IR: st.lists(st.integers(0, 65535), min_size=8, max_size=8),
        m.WHEELS: st.lists(st.integers(-32768, 32767), min_size=2, max_size=2),
        m.POSE: st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=3, max_size=3),
        m.DA: st.lists(st.floats(), min_size=1, max_size=1),
        m.EVENT: st.lists(st.integers(0, 255), min_size=1, max_size=1),
    }[kind]


messages = st.sampled_from(sorted(m.BODIES)).flatmap(
    lambda kind: st.tuples(st.just(kind), st.integers(0, 2 ** 32 - 1), st.floats(), values_for(kind)))


def decode_or_error(data, expect=None):
    try:
        msg = m.decode(data, expect)
    except m.MessageError:
        return None
    assert isinstance(msg, m.Message) and msg.kind in m.BODIES
    assert m.encode(msg.kind, msg.seq, msg.t, msg.values) == bytes(data)     # what decodes re-encodes exactly
    return msg


@cases(500)
@given(st.one_of(st.binary(max_size=64), st.binary(max_size=40).map(lambda b: b"EP\x01" + b)),
       st.sampled_from([None, m.IR, m.POSE]))
def test_message_decode_arbitrary_bytes(data, expect):
    decode_or_error(data, expect)


@cases(400)
@given(messages, st.data())
def test_message_decode_mutated(message, data):
    decode_or_error(mutate(m.encode(*message), data.draw))


@cases(400)
@given(messages)
def test_message_round_trip(message):
    kind, seq, t, values = message
    raw = m.encode(kind, seq, t, values)
    msg = m.decode(raw, expect=kind)
    assert (msg.kind, msg.seq) == (kind, seq)
    assert m.encode(msg.kind, msg.seq, msg.t, msg.values) == raw
    if kind in (m.IR, m.WHEELS, m.EVENT):
        assert list(msg.values) == values


# ---- controller/state_io.py -------------------------------------------------------------------
ARCHIVE = Brain(seeds=[1, 2]).to_bytes()


def load_or_error(data):
    try:
        state, network, params, meta = state_io.from_bytes(data, source="fuzz")
    except StateError as exc:
        assert str(exc).startswith("fuzz: ")
        return None
    assert state.n_agents >= 1 and isinstance(meta, dict)
    return state


@cases(200)
@given(st.one_of(st.binary(max_size=300), st.binary(max_size=200).map(lambda b: b"PK\x03\x04" + b)))
def test_state_archive_arbitrary_bytes(data):
    load_or_error(data)


@cases(300)
@given(st.data())
def test_state_archive_mutated(data):
    load_or_error(mutate(ARCHIVE, data.draw))


def members():
    with zipfile.ZipFile(io.BytesIO(ARCHIVE)) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


MEMBERS = members()
MANIFEST = json.loads(MEMBERS["manifest.json"])
json_values = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(-2 ** 70, 2 ** 70), st.floats(),
                                     st.text(max_size=8)),
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                                      max_size=4), max_leaves=12)


@cases(200)
@given(st.data())
def test_state_archive_crafted_manifest_and_members(data):
    """Well-formed ZIPs whose manifest fields or .npy members are replaced: the validation layer's turn."""
    manifest = json.loads(json.dumps(MANIFEST))
    path = data.draw(st.sampled_from([("version",), ("n_agents",), ("network",), ("network", "initial_weights"),
                                      ("network", "input_node"), ("params",), ("params", "tau"), ("arrays",),
                                      ("meta",), ("format",)]))
    node = manifest
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = data.draw(json_values)
    files = dict(MEMBERS, **{"manifest.json": json.dumps(manifest).encode()})
    if data.draw(st.booleans()):
        name = data.draw(st.sampled_from(sorted(n for n in files if n.endswith(".npy"))))
        files[name] = mutate(files[name], data.draw)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, content in files.items():
            zf.writestr(name, content)
    load_or_error(buf.getvalue())


# ---- firmware_bridge/config.py ----------------------------------------------------------------
TMP = tempfile.TemporaryDirectory(prefix="fuzz-configs-")
DIR = Path(TMP.name)
(DIR / "r.toml").write_text('[robot]\nid = "r"\nmodel = "e-puck1"\nmarker_id = 1\n'
                            '[transport]\nkind = "serial"\nport = "/dev/x"\n')

toml_values = st.one_of(
    st.integers(-10 ** 20, 10 ** 20).map(str), st.floats().map(lambda f: repr(f).replace("inf", "inf")),
    st.sampled_from(["nan", "inf", "-inf", "true", "false", '"e-puck1"', '"serial"', '"emulated"', '"r.toml"',
                     '"a/b"', '""', "[]", "[1, 2]", '["r.toml"]', '["r.toml", "r.toml"]', "[0, 0, 0, 0, 0, 0, 0, 0]",
                     "[[1, 2], [3, 4], [5, 6], [7, 8]]", "{ x = 1 }", "1979-05-27", "[", '"', "0x1F"]),
    st.text(max_size=12).map(json.dumps))
toml_keys = st.sampled_from(["id", "model", "marker_id", "kind", "port", "wheel_radius_m", "axle_m", "ir_baseline",
                             "ir_offsets", "name", "width_m", "height_m", "corners_px", "x", "y", "heading_deg",
                             "mode", "connect", "robots", "calibration.axle_m", "robot.id"])
toml_lines = st.one_of(
    st.sampled_from(["[robot]", "[transport]", "[calibration]", "[lab]", "[arena]", "[zenoh]", "[[start_poses]]",
                     "[robot.sub]", "[[robots]]", "", "# comment", "[", "]"]),
    st.builds(lambda k, v: f"{k} = {v}", toml_keys, toml_values),
    st.text(max_size=20))


def toml_text(valid: str):
    """Lines of a valid file, with generated lines inserted, replaced or dropped."""
    base = valid.splitlines()
    return st.lists(st.one_of(st.sampled_from(base), toml_lines), max_size=25).map("\n".join)


ROBOT_TEXT = (DIR / "r.toml").read_text() + "[calibration]\naxle_m = 0.053\nir_baseline = [1, 2, 3, 4, 5, 6, 7, 8]\n"
LAB_TEXT = ('robots = ["r.toml"]\n[lab]\nname = "x"\n[arena]\nwidth_m = 1.0\nheight_m = 1.0\n'
            'corners_px = [[1, 2], [3, 4], [5, 6], [7, 8]]\n[[start_poses]]\nx = 0.5\ny = 0.5\nheading_deg = 0\n'
            '[zenoh]\nmode = "peer"\nconnect = []\n')


def load_or_config_error(loader, text, kind):
    path = DIR / "fuzz.toml"
    path.write_text(text)
    try:
        config = loader(path)
    except ConfigError as exc:
        assert str(exc).startswith(str(path)) or "r.toml" in str(exc)
        return None
    assert isinstance(config, kind)
    return config


@cases(600)
@given(st.one_of(toml_text(ROBOT_TEXT), st.text(max_size=200)))
def test_robot_config_text(text):
    robot = load_or_config_error(load_robot, text, RobotConfig)
    if robot is not None:
        assert robot.model in ("e-puck1", "e-puck2") and robot.marker_id >= 0 and "/" not in robot.id
        assert robot.ir_baseline is None or (len(robot.ir_baseline) == 8 and in_range(robot.ir_baseline))
        assert 0.01 < robot.wheel_radius_m < 0.03 and math.isfinite(robot.axle_m)


@cases(400)
@given(st.one_of(toml_text(LAB_TEXT), st.text(max_size=200)))
def test_lab_config_text(text):
    lab = load_or_config_error(load_lab, text, LabConfig)
    if lab is not None:
        w, h = lab.arena_size_m
        assert all(0 < x < w and 0 < y < h and math.isfinite(a) for x, y, a in lab.start_poses)
        assert lab.robots and all(isinstance(c, str) for c in lab.zenoh_connect)


def test_the_valid_seeds_are_valid():
    """The fuzzers' starting points parse (else the mutations would only test error paths)."""
    assert load_or_config_error(load_robot, ROBOT_TEXT, RobotConfig).ir_baseline == (1, 2, 3, 4, 5, 6, 7, 8)
    assert load_or_config_error(load_lab, LAB_TEXT, LabConfig).robots[0].id == "r"
    assert load_or_error(ARCHIVE) is not None
    with pytest.raises(StateError):
        state_io.from_bytes(ARCHIVE[:-1])
