"""e-puck2 over CAN: Aseba messages and CAN framing, the emulated node, the backend's link handling.

Every emulator gets its own virtual-bus channel (unique_channel), so parallel tests do not cross-talk.
Hypothesis properties run 200 + 200 + 300 + 100 = 800 generated examples in total (max_examples below,
no deadline; database off so runs do not depend on earlier failures).
"""
import math
import shutil
import time
from pathlib import Path

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller import backends
from firmware_bridge import aseba
from firmware_bridge.config import ConfigError, load_lab
from firmware_bridge.lab import load_runnable_lab, open_lab
from firmware_bridge.backend import LinkError
from firmware_bridge.emulators.can_emulator import CanEpuck2Emulator, unique_channel
from firmware_bridge.emulators.can_emulator import STOCK_VARIABLES
from firmware_bridge.can_transport import CanEpuck2Backend, VariableMap

pytest_plugins = ["controller.conformance"]
CAN_LAB = Path(__file__).resolve().parents[1] / "hw_configs" / "emulated_lab_can" / "lab.toml"
PROPERTY = {"deadline": None, "database": None, "suppress_health_check": [HealthCheck.too_slow]}


# ---- messages -------------------------------------------------------------------------------
def test_message_layouts_byte_by_byte():
    assert aseba.encode(aseba.GetVariables(42, 59, 8)) == bytes.fromhex("0ba0 2a00 3b00 0800")
    assert aseba.encode(aseba.SetVariables(42, 67, (500, -200))) == bytes.fromhex("0ca0 2a00 4300 f401 38ff")
    assert aseba.encode(aseba.Variables(59, (1, 4095))) == bytes.fromhex("0590 3b00 0100 ff0f")
    assert aseba.decode(bytes.fromhex("0590 3b00 0100 ff0f")) == aseba.Variables(59, (1, 4095))


def test_unknown_message_types_pass_through():
    assert aseba.decode(b"\x0a\x90\x01\x00") == aseba.OtherMessage(0x900A, b"\x01\x00")   # EXECUTION_STATE_CHANGED
    assert aseba.encode(aseba.OtherMessage(0x900A, b"\x01\x00")) == b"\x0a\x90\x01\x00"


def test_discovery_messages_byte_by_byte():
    assert aseba.encode(aseba.ListNodes()) == bytes.fromhex("11a0 0500")
    assert aseba.decode(bytes.fromhex("0c90 0500")) == aseba.NodePresent(5)
    assert aseba.encode(aseba.GetNodeDescription(42)) == bytes.fromhex("10a0 2a00 0500")
    assert aseba.decode(bytes.fromhex("0190 0800 0f") + b"prox.horizontal") == \
        aseba.NamedVariableDescription(8, "prox.horizontal")
    header = aseba.Description("e-puck2", 5, 1536, 32, 315, 18, 2, 27)
    assert aseba.decode(aseba.encode(header)) == header
    with pytest.raises(aseba.AsebaError, match="string runs past"):
        aseba.decode(bytes.fromhex("0190 0800 0f") + b"prox")
    assert aseba.variable_addresses([aseba.NamedVariableDescription(2, "a"), aseba.NamedVariableDescription(8, "b")]) \
        == {"a": (0, 2), "b": (2, 8)}


@pytest.mark.parametrize("data, problem", [
    (b"\x0b", "at least its 2-byte type"),
    (bytes.fromhex("0590 3b00 01"), "not whole 16-bit words"),
    (bytes.fromhex("0ba0 2a00 3b00"), "GetVariables .* needs 3 words"),
    (bytes.fromhex("0ca0 2a00"), "SetVariables .* needs dest and start"),
    (bytes.fromhex("0590"), "Variables .* needs a start word"),
    (b"\x05\x90" + bytes(600), "exceeds Aseba's 518-byte maximum"),
])
def test_malformed_messages_are_named(data, problem):
    with pytest.raises(aseba.AsebaError, match=problem):
        aseba.decode(data)


def test_values_outside_a_word_are_refused():
    with pytest.raises(aseba.AsebaError, match="out of range"):
        aseba.encode(aseba.SetVariables(42, 67, (40000, 0)))
    with pytest.raises(aseba.AsebaError, match="518-byte"):
        aseba.encode(aseba.Variables(0, (0,) * 300))


# ---- framing --------------------------------------------------------------------------------
def test_fragments_follow_can_net():
    twenty = aseba.encode(aseba.Variables(59, tuple(range(8))))
    frames = aseba.fragment(twenty, 42)
    assert [i for i, _ in frames] == [0x12A, 0x02A, 0x22A]            # first, middle, last from node 42
    assert [len(d) for _, d in frames] == [8, 8, 4] and b"".join(d for _, d in frames) == twenty
    assert aseba.fragment(bytes(8), 7) == [(0x307, bytes(8))]         # <= 8 bytes: one single frame
    request = aseba.fragment(aseba.encode(aseba.GetVariables(42, 59, 8)), 1)
    assert request == [(0x301, bytes.fromhex("0ba0 2a00 3b00 0800"))]  # the id names the sender (host 1)
    assert [(i >> 8, len(d)) for i, d in aseba.fragment(bytes(9), 7)] == [(1, 8), (2, 1)]
    assert [(i >> 8, len(d)) for i, d in aseba.fragment(bytes(16), 7)] == [(1, 8), (2, 8)]
    with pytest.raises(aseba.FramingError, match="node id must be 0..255"):
        aseba.fragment(bytes(4), 256)


def test_interleaved_multi_frame_messages_reassemble_per_node():
    a, b = bytes(range(2, 22)), bytes(range(100, 130))
    fa, fb = aseba.fragment(a, 42), aseba.fragment(b, 43)
    r = aseba.Reassembler()
    out = [r.feed(*f) for pair in zip(fa, fb) for f in pair] + [r.feed(*f) for f in fb[len(fa):]]
    assert [m for m in out if m] == [(42, a), (43, b)]
    assert r.pending() == {}


FIRST, MIDDLE, LAST, SINGLE = 0x12A, 0x02A, 0x22A, 0x32A


@pytest.mark.parametrize("frames, problem", [
    ([(MIDDLE, bytes(8))], "node 42: middle frame without a first frame"),
    ([(LAST, bytes(3))], "node 42: last frame without a first frame"),
    ([(FIRST, bytes(7))], "first frame with 7 bytes"),
    ([(FIRST, bytes(8)), (MIDDLE, bytes(5))], "middle frame with 5 bytes"),
    ([(FIRST, bytes(8)), (LAST, b"")], "empty last frame"),
    ([(SINGLE, b"\x05")], "single frame of 1 byte"),
    ([(SINGLE, bytes(9))], "9 data bytes"),
    ([(0x52A, bytes(4))], "frame type 5 is not an Aseba frame type"),
    ([(0x900, bytes(4))], "not an 11-bit standard id"),
    ([(FIRST, bytes(8))] + [(MIDDLE, bytes(8))] * 64, "grew past Aseba's 518-byte maximum"),
])
def test_malformed_frames_raise_and_the_reassembler_recovers(frames, problem):
    r = aseba.Reassembler()
    with pytest.raises(aseba.FramingError, match=problem):
        for frame in frames:
            r.feed(*frame)
    good = bytes(range(2, 22))
    assert [m for m in (r.feed(*f) for f in aseba.fragment(good, 42)) if m] == [(42, good)]


def test_extended_and_remote_frames_are_refused():
    r = aseba.Reassembler()
    with pytest.raises(aseba.FramingError, match="extended-id"):
        r.feed(SINGLE, bytes(4), is_extended_id=True)
    with pytest.raises(aseba.FramingError, match="RTR"):
        r.feed(SINGLE, bytes(4), is_remote_frame=True)


def test_a_lost_last_frame_costs_only_that_message():
    r = aseba.Reassembler()
    r.feed(FIRST, bytes(8))                                   # ... its last frame never comes
    good = bytes(range(2, 22))
    assert [m for m in (r.feed(*f) for f in aseba.fragment(good, 42)) if m] == [(42, good)]
    r.feed(FIRST, bytes(8))
    assert r.feed(SINGLE, b"\x05\x90\x01\x00") == (42, b"\x05\x90\x01\x00")
    assert r.dropped_incomplete == 2


# ---- properties (hypothesis) ----------------------------------------------------------------
node_ids = st.integers(0, aseba.MAX_NODE_ID)
words = st.integers(0, 0xFFFF)
values = st.lists(st.integers(-0x8000, 0x7FFF), max_size=200).map(tuple)


@settings(max_examples=200, **PROPERTY)
@given(message=st.binary(min_size=2, max_size=aseba.MAX_MESSAGE_SIZE), node=node_ids)
def test_property_fragment_then_reassemble_is_identity(message, node):
    frames = aseba.fragment(message, node)
    assert len(frames) == math.ceil(len(message) / 8)
    assert all(1 <= len(d) <= 8 and i & 0xFF == node and i <= 0x7FF for i, d in frames)
    r = aseba.Reassembler()
    results = [r.feed(i, d) for i, d in frames]
    assert results[:-1] == [None] * (len(frames) - 1) and results[-1] == (node, message)


@settings(max_examples=200, **PROPERTY)
@given(message=st.one_of(st.builds(aseba.GetVariables, words, words, words),
                         st.builds(aseba.SetVariables, words, words, values),
                         st.builds(aseba.Variables, words, values)))
def test_property_decode_inverts_encode(message):
    assert aseba.decode(aseba.encode(message)) == message


@settings(max_examples=300, **PROPERTY)
@given(frames=st.lists(st.tuples(st.integers(0, 0x7FF), st.binary(max_size=9)), max_size=80))
def test_property_arbitrary_frames_give_framing_errors_or_bounded_messages(frames):
    r = aseba.Reassembler()
    for arbitration_id, data in frames:
        try:
            out = r.feed(arbitration_id, data)
        except aseba.FramingError as exc:
            assert "frame" in str(exc) or "message" in str(exc)
            continue
        if out is not None:
            node, message = out
            assert node == arbitration_id & 0xFF and 2 <= len(message) <= aseba.MAX_MESSAGE_SIZE
            try:
                aseba.decode(message)
            except aseba.AsebaError:
                pass
    assert all(size <= aseba.MAX_MESSAGE_SIZE for size in r.pending().values())


@settings(max_examples=100, **PROPERTY)
@given(messages=st.dictionaries(node_ids, st.binary(min_size=2, max_size=80), min_size=1, max_size=5),
       data=st.data())
def test_property_any_interleaving_of_nodes_reassembles_every_message(messages, data):
    queues = {node: aseba.fragment(m, node) for node, m in messages.items()}
    r, done = aseba.Reassembler(), {}
    while queues:
        node = data.draw(st.sampled_from(sorted(queues)))
        out = r.feed(*queues[node].pop(0))
        if not queues[node]:
            del queues[node]
        if out:
            done[out[0]] = out[1]
    assert done == messages


# ---- the emulated node and the backend ------------------------------------------------------
@pytest.fixture
def rig():
    """make(n_nodes, **backend kwargs) -> (backend, emulators); everything is closed afterwards."""
    made = []

    def make(n=1, emulator_kwargs=None, **kwargs):
        channel = unique_channel()
        emulators = [CanEpuck2Emulator(channel, node_id=42 + i, seed=i, **(emulator_kwargs or {}))
                     for i in range(n)]
        made.extend(emulators)
        kwargs = {"timeout": 0.1, "retries": 2, **kwargs}
        backend = CanEpuck2Backend(node_ids=[e.node_id for e in emulators], interface="virtual",
                                   channel=channel, ignore_config=True, **kwargs)
        made.append(backend)
        return backend, emulators
    yield make
    for thing in reversed(made):
        (thing.close if isinstance(thing, CanEpuck2Backend) else thing.stop)()


def test_the_node_answers_get_variables_in_real_frames():
    channel = unique_channel()
    emu = CanEpuck2Emulator(channel, node_id=42)
    host = can.Bus(interface="virtual", channel=channel, ignore_config=True)
    try:
        for i, d in aseba.fragment(aseba.encode(aseba.GetVariables(42, 59, 8)), 1):
            host.send(can.Message(arbitration_id=i, data=d, is_extended_id=False))
        frames = [host.recv(timeout=1.0) for _ in range(3)]
        assert [(f.arbitration_id, len(f.data), f.is_extended_id) for f in frames] == \
            [(0x12A, 8, False), (0x02A, 8, False), (0x22A, 4, False)]
        r = aseba.Reassembler()
        node, data = next(m for m in (r.feed(f.arbitration_id, f.data) for f in frames) if m)
        reply = aseba.decode(data)
        assert node == 42 and reply.start == 59 and len(reply.values) == 8
        assert all(0 < v < 300 for v in reply.values)               # open arena: ambient-level readings
    finally:
        host.shutdown()
        emu.stop()


def test_proximity_follows_the_simulated_body(rig):
    backend, (near, _) = rig(2)
    near.world.place(0, (0.96, 0.5, 0.0))                            # facing the x = 1 wall, about 1 cm off
    raw = backend.read_proximity()
    assert raw.shape == (2, 8) and raw.dtype == np.int32
    assert raw[0, 0] > 1000 and raw[0, 7] > 1000                     # ps0 and ps7 are the front sensors
    assert raw[1].max() < 300


def test_wheel_commands_reach_the_motor_targets(rig):
    backend, (a, b) = rig(2)
    backend.set_wheel_speeds([[500, -300], [5000, 12.4]])
    assert a.speeds.tolist() == [500, -300] and b.speeds.tolist() == [1000, 12]
    assert a.memory[67] == 500 and a.memory[68] == -300                # right after gyro, as described
    backend.stop()
    backend.advance(0.5)                       # both drove for the ms between the commands; let them settle
    a_start, b_stopped = a.world.poses()[1][0], b.world.poses()[1][0]
    backend.set_wheel_speeds([[400, 400], [0, 0]])
    backend.advance(0.5)
    assert a.world.poses()[1][0, 0] - a_start[0] > 0.02 and np.allclose(b.world.poses()[1][0], b_stopped, atol=1e-9)


def test_variable_addresses_come_from_the_node_description(rig):
    layout = (*STOCK_VARIABLES, ("motor.right.target", 1), ("user.thing", 4), ("motor.left.target", 1),
              ("prox.horizontal", 8))                                   # any order, not contiguous
    backend, (emu,) = rig(1, emulator_kwargs={"firmware": layout})
    assert backend.variables[42] == VariableMap(prox=65, motor_left_target=64, motor_right_target=59)
    backend.set_wheel_speeds([[250, -250]])
    assert emu.memory[64] == 250 and emu.memory[59] == -250 and emu.speeds.tolist() == [250, -250]
    assert emu.received["ListNodes"] >= 1 and emu.received["GetNodeDescription"] == 1
    with pytest.raises(ValueError, match="overlap"):
        VariableMap(prox=60, motor_left_target=67, motor_right_target=64)


def test_a_stock_robot_is_refused_naming_the_missing_variables_without_a_write():
    channel = unique_channel()
    emu = CanEpuck2Emulator(channel, firmware="stock")
    try:
        with pytest.raises(LinkError, match="does not expose prox.horizontal, motor.left.target, "
                                            "motor.right.target; nothing was written"):
            CanEpuck2Backend(interface="virtual", channel=channel, ignore_config=True, timeout=0.1)
        assert emu.received["SetVariables"] == 0 and emu.received["GetVariables"] == 0
    finally:
        emu.stop()


def test_nodes_built_differently_each_get_their_own_addresses():
    channel = unique_channel()
    layout = (*STOCK_VARIABLES, ("user.thing", 10), ("prox.horizontal", 8), ("motor.left.target", 1),
              ("motor.right.target", 1))
    a, b = CanEpuck2Emulator(channel, node_id=42), CanEpuck2Emulator(channel, node_id=43, firmware=layout, seed=1)
    backend = CanEpuck2Backend(node_ids=[42, 43], interface="virtual", channel=channel, ignore_config=True,
                               timeout=0.1)
    try:
        b.world.place(0, (0.96, 0.5, 0.0))
        raw = backend.read_proximity()
        assert raw[1, 0] > 1000 and raw[0].max() < 300
        backend.set_wheel_speeds([[100, 100], [-200, 200]])
        assert a.speeds.tolist() == [100, 100] and b.speeds.tolist() == [-200, 200]
    finally:
        backend.close()
        a.stop()
        b.stop()


def test_the_description_takes_dozens_of_messages_and_get_description_is_ignored():
    channel = unique_channel()
    emu = CanEpuck2Emulator(channel)
    host = can.Bus(interface="virtual", channel=channel, ignore_config=True)
    try:
        for message in (aseba.OtherMessage(aseba.GET_DESCRIPTION, bytes([5, 0])), aseba.GetNodeDescription(42)):
            for i, d in aseba.fragment(aseba.encode(message), 1):
                host.send(can.Message(arbitration_id=i, data=d, is_extended_id=False))
        r, messages, start = aseba.Reassembler(), [], time.monotonic()
        while (frame := host.recv(timeout=0.5)) is not None:
            if (whole := r.feed(frame.arbitration_id, frame.data)) is not None:
                messages.append(aseba.decode(whole[1]))
        took = time.monotonic() - start - 0.5
        header = messages[0]
        assert isinstance(header, aseba.Description) and header.n_variables == 18
        assert len(messages) == 1 + 18 + header.n_local_events + header.n_native_functions > 24
        assert 0.3 < took < 0.8                                     # spread over about 0.4 s
        assert emu.received["GetDescription"] == 1 and emu.received["GetNodeDescription"] == 1
    finally:
        host.shutdown()
        emu.stop()


def test_a_lost_wheel_command_is_read_back_and_resent(rig):
    backend, (emu,) = rig(1)
    emu.pause(0.15)                          # the SetVariables and the first read-backs are lost
    backend.set_wheel_speeds([[300, 300]])   # read-back tries at 0, 0.1, 0.2 s: the last sees (0, 0)
    assert emu.speeds.tolist() == [300, 300] and emu.received["SetVariables"] == 1


def test_without_read_back_a_lost_wheel_command_goes_unnoticed(rig):
    backend, (emu,) = rig(1, verify_writes=False)
    emu.pause(0.3)
    backend.set_wheel_speeds([[300, 300]])
    time.sleep(0.4)                          # the node listens again, but nothing re-sends the command
    assert emu.speeds.tolist() == [0, 0]


def test_lost_replies_are_retried(rig):
    backend, (emu,) = rig(1, retries=2)
    before = emu.received["GetVariables"]
    emu.lose_next(2)
    assert backend.read_proximity().shape == (1, 8)
    assert emu.received["GetVariables"] - before == 3


def test_replies_that_never_come_are_a_link_error_naming_the_node(rig):
    backend, (emu,) = rig(1, timeout=0.05, retries=1)
    emu.lose_replies = 1.0
    with pytest.raises(LinkError, match=r"CAN virtual:.*no valid reply from Aseba node\(s\) \[42\] after 2 "
                                        r"attempts .*nothing received"):
        backend.read_proximity()


def test_garbled_replies_are_retried_and_reported(rig):
    backend, (emu,) = rig(1, retries=10)
    emu.garble = 0.3
    for _ in range(20):
        assert backend.read_proximity().max() <= 4095
    assert emu.received["GetVariables"] > 21                        # some replies had to be asked again
    emu.garble, backend._link.retries = 1.0, 2
    with pytest.raises(LinkError, match="no valid reply") as failure:
        backend.read_proximity()
    assert "nothing received" not in str(failure.value)             # the garbled frames are counted


def test_a_robot_that_leaves_the_bus_is_a_link_error_and_close_still_works(rig):
    closed = []
    backend, (emu,) = rig(1, timeout=0.05, retries=1, on_close=lambda: closed.append(True))
    emu.drop()
    with pytest.raises(LinkError, match=r"node\(s\) \[42\]"):
        backend.read_proximity()
    backend.close()
    assert closed == [True]


def test_opening_without_the_robot_on_the_bus_fails_clearly():
    channel = unique_channel()
    with pytest.raises(LinkError, match=r"node\(s\) \[42, 43\] did not answer ListNodes.*selector 0"):
        CanEpuck2Backend(node_ids=[42, 43], interface="virtual", channel=channel, ignore_config=True,
                         timeout=0.05, retries=0)


def test_an_unknown_can_interface_is_a_link_error():
    with pytest.raises(LinkError, match="cannot open CAN no-such-interface:x"):
        CanEpuck2Backend(interface="no-such-interface", channel="x", ignore_config=True)


@pytest.mark.parametrize("kwargs, problem", [
    ({"node_ids": [42, 42]}, "distinct"),
    ({"node_ids": [1]}, "differ from host_id 1"),
    ({"node_ids": [300]}, "0..255"),
    ({"node_ids": []}, "at least one node id"),
    ({"watchdog_s": 0}, "watchdog_s"),
    ({"perception": ["tof"]}, "'tof' is not available on the epuck2-can backend"),
    ({"ids": ["a", "a"]}, "distinct robot ids"),
])
def test_bad_configuration_is_refused_before_opening_the_bus(kwargs, problem):
    with pytest.raises(ValueError, match=problem):
        CanEpuck2Backend(interface="virtual", channel=unique_channel(), ignore_config=True, **kwargs)


def wait_until(condition, limit_s: float) -> float:
    start = time.monotonic()
    while not condition():
        if time.monotonic() - start > limit_s:
            raise AssertionError(f"not within {limit_s} s")
        time.sleep(0.01)
    return time.monotonic() - start


def test_the_watchdog_stops_a_robot_left_without_commands(rig):
    backend, (emu,) = rig(1, watchdog_s=0.2)
    backend.set_wheel_speeds([[400, 400]])
    assert emu.speeds.tolist() == [400, 400]
    wait_until(lambda: backend.watchdog_stops == 1, 2.0)       # counted once the stop is read back
    assert emu.speeds.tolist() == [0, 0] and emu.memory[67] == 0


def test_the_watchdog_keeps_trying_while_the_node_is_silent_then_stops_it(rig):
    """As on serial: a failed stop leaves the watchdog armed, so the robot is stopped once it answers."""
    backend, (emu,) = rig(1, watchdog_s=0.1, timeout=0.05, retries=0)
    backend.set_wheel_speeds([[400, 400]])
    emu.pause(0.6)                           # silent: each stop attempt (write, read back) fails
    time.sleep(0.45)
    assert emu.speeds.tolist() == [400, 400] and backend.watchdog_stops == 0
    stopped = wait_until(lambda: backend.watchdog_stops == 1, 2.0)
    print(f"stopped {stopped:.2f} s after the first failed attempts")
    assert emu.speeds.tolist() == [0, 0]


def test_a_failed_wheel_command_leaves_the_watchdog_armed(rig):
    backend, (emu,) = rig(1, watchdog_s=0.1, timeout=0.05, retries=0)
    backend.set_wheel_speeds([[300, 300]])
    emu.pause(0.3)
    with pytest.raises(LinkError):
        backend.stop()                       # the robot may still be driving: it is
    assert emu.speeds.tolist() == [300, 300]
    wait_until(lambda: backend.watchdog_stops == 1, 2.0)
    assert emu.speeds.tolist() == [0, 0]


def test_without_the_watchdog_the_robot_keeps_going(rig):
    backend, (emu,) = rig(1, watchdog_s=None)
    backend.set_wheel_speeds([[400, 400]])
    time.sleep(0.4)
    assert emu.speeds.tolist() == [400, 400]


def test_close_stops_the_robots(rig):
    backend, emulators = rig(2, watchdog_s=None)
    backend.set_wheel_speeds([[300, 300], [-300, 300]])
    backend.close()
    assert all(e.speeds.tolist() == [0, 0] for e in emulators)
    backend.close()                                                 # idempotent


# ---- a lab of CAN e-puck2s ------------------------------------------------------------------
def test_the_emulated_can_lab_opens_through_the_registry(monkeypatch):
    created = []
    create = backends.create
    monkeypatch.setattr(backends, "create", lambda name, **kw: created.append(name) or create(name, **kw))
    with open_lab(CAN_LAB) as backend:
        assert created == ["epuck2-can"] and isinstance(backend, CanEpuck2Backend)
        assert backend.robot_ids == ("emu-0", "emu-1") and backend.node_ids == (42, 43)
        t, poses = backend.emulated_world.poses()
        assert np.allclose(poses[:, :2], [[0.8275, 1.0], [1.1725, 1.0]])      # the lab's start poses
        backend.set_wheel_speeds([[300, 300], [300, 300]])                    # towards each other
        backend.advance(0.5)
        backend.stop()
        moved = backend.emulated_world.poses()[1][:, 0] - poses[:, 0]
        assert moved[0] > 0.01 and moved[1] < -0.01
        far = backend.read_proximity()
        backend.emulated_world.place(0, (0.96, 1.0, 0.0))
        backend.emulated_world.place(1, (1.04, 1.0, math.pi))                # shells 9 mm apart
        near = backend.read_proximity()
        assert far.max() < 300 < near[:, 0].min()        # skirts: each sees the other above the open-arena level


def test_the_emulated_can_lab_passes_the_conformance_suite(conformance_check):
    conformance_check(lambda: open_lab(CAN_LAB))


def can_lab(tmp_path, robot_edit=None, lab_edit=None) -> Path:
    lab = tmp_path / "lab"
    shutil.copytree(CAN_LAB.parent, lab)
    for path, edit in ((lab / "robots" / "emu-1.toml", robot_edit), (lab / "lab.toml", lab_edit)):
        if edit:
            path.write_text(edit(path.read_text()))
    return lab / "lab.toml"


def test_a_lab_of_can_robots_defaults_to_the_can_backend(tmp_path):
    path = can_lab(tmp_path, lab_edit=lambda t: t.replace('backend = "epuck2-can"', ""))
    lab = load_lab(path)
    assert lab.backend == "epuck2-can" and [r.node_id for r in lab.robots] == [42, 43]
    assert load_lab(CAN_LAB.parent.parent / "emulated_lab" / "lab.toml").backend == "epuck1"
    assert load_lab(CAN_LAB.parent.parent / "emulated_lab_tof" / "lab.toml").backend == "epuck2"


@pytest.mark.parametrize("robot_edit, lab_edit, message", [
    (None, lambda t: t.replace('"epuck2-can"', '"epuck2-cann"'),
     "lab.toml: backend: must be one of epuck1, epuck2, epuck2-can, got 'epuck2-cann'"),
    (lambda t: t.replace("node_id = 43", "node_id = 42"), None,
     "lab.toml: robots[1]: emu-1.toml has the same transport.node_id (42) as emu-0.toml"),
    (lambda t: t.replace("node_id = 43", "node_id = 256"), None, "emu-1.toml: transport.node_id: must be int <= 255"),
    (lambda t: t.replace('kind = "can"', 'kind = "serial"'), None,
     "emu-1.toml: transport.node_id: only for kind = \"can\", this robot is 'serial'"),
    (lambda t: t.replace('kind = "can"', 'kind = "serial"').replace("node_id = 43", ""), None,
     "emu-1.toml: transport.kind: is 'serial', but the lab's backend 'epuck2-can' drives e-puck2 robots over can"),
    (lambda t: t.replace('model = "e-puck2"', 'model = "e-puck1"'), None,
     "emu-1.toml: robot.model: is 'e-puck1', but the lab's backend 'epuck2-can'"),
    (lambda t: t.replace('port = "emulated"', 'port = "can0"'), None,
     "emu-1.toml: transport.port: a CAN lab's robots share one bus: socketcan:can0 differs from emu-0.toml's"),
    (lambda t: t.replace('source = "ir"', 'source = "tof"'), None,
     "emu-1.toml: perception.source: 'tof' needs e-puck2s on serial (backend epuck2)"),
])
def test_a_can_lab_that_cannot_open_is_refused_naming_file_and_key(tmp_path, robot_edit, lab_edit, message):
    with pytest.raises(ConfigError) as err:
        load_runnable_lab(can_lab(tmp_path, robot_edit, lab_edit))
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.realtime
def test_a_lab_dry_run_on_can_epuck2s(tmp_path):
    """`run pair --lab` on the CAN lab: the whole lab path (lab node, simulated camera, tracker, observer,
    homing) as on the serial emulated lab; both episodes have the learner respond and the observer judge."""
    import csv
    import json

    from chains.cli import main
    from chains.schemas import validate

    out = tmp_path / "can-pair"
    assert main(["run", "pair", "--runs", "1", "--t-learn", "30s", "--lab", str(CAN_LAB), "--clock-scale", "2",
                 "--no-progress", "--no-render", "--out", str(out)]) == 0
    validate(json.loads((out / "summary.json").read_text()))
    episodes = list(csv.DictReader((out / "episodes.csv").open()))
    assert [e["episode"] for e in episodes] == ["0", "1"]
    assert all(e["learner_responses"] and e["observer"] for e in episodes), episodes
