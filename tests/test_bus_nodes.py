"""Every component as a bus node: same numbers as in-process, brain swaps, presence and faults.

All sessions are on loopback with multicast scouting off and explicit free ports; every process a
test starts is stopped by it (BusStack.close, or terminate/join here).
"""
from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import signal
import threading
import time

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")

from chains.bus_stack import BusStack, free_endpoint  # noqa: E402
from chains.cli import main  # noqa: E402
from chains.nodes import world_main  # noqa: E402
from chains.pair import PairConfig, run_pairs  # noqa: E402
from chains.schemas import validate  # noqa: E402
from controller.bus import messages as m  # noqa: E402
from controller import state_io  # noqa: E402
from controller.bus.session import BrainServiceError, get_brain, session_config, set_brain  # noqa: E402
from controller.bus.controller_node import ControllerNode  # noqa: E402
from controller.bus.topics import alive_key, robot_prefix, topic  # noqa: E402


def _summary(path):
    return json.loads((path / "summary.json").read_text())


def test_the_acceptance_pair_command_gives_the_same_responses_and_weights_over_the_bus(tmp_path):
    args = ["run", "pair", "--runs", "2", "--t-learn", "2m", "--seed", "3", "--no-render", "--no-progress"]
    assert main(args + ["--out", str(tmp_path / "local")]) == 0
    assert main(args + ["--bus", "--out", str(tmp_path / "bus")]) == 0
    validate(_summary(tmp_path / "bus"))                                   # the same schema (docs/files.md)
    local, bus = _summary(tmp_path / "local")["runs"], _summary(tmp_path / "bus")["runs"]
    assert [r["responses"] for r in local] == [r["responses"] for r in bus]
    assert [r["final_weights"] for r in local] == [r["final_weights"] for r in bus]
    assert local == bus
    assert any(x is not None for r in local for x in r["responses"])      # the run did something


def test_a_three_learner_chain_over_the_bus_switches_agents_by_brain_swap(tmp_path):
    args = ["run", "chain", "--runs", "2", "--generations", "4", "--t-learn", "1m", "--seed", "5", "--no-progress"]
    assert main(args + ["--out", str(tmp_path / "local")]) == 0
    assert main(args + ["--bus", "--out", str(tmp_path / "bus")]) == 0
    validate(_summary(tmp_path / "bus"))
    assert _summary(tmp_path / "local")["chains"] == _summary(tmp_path / "bus")["chains"]
    outgoing = sorted(p.name for p in (tmp_path / "bus" / "outgoing").iterdir())
    # generation 2 replaces the learners of generation 1 (the experts have no brain); generation 3 both agents
    assert outgoing == ["before_generation_2_a0_r1.npz", "before_generation_2_a1_r1.npz",
                        "before_generation_3_a0_r0.npz", "before_generation_3_a0_r1.npz",
                        "before_generation_3_a1_r0.npz", "before_generation_3_a1_r1.npz"]
    state, _, _, _ = state_io.load(tmp_path / "bus" / "outgoing" / "before_generation_3_a0_r0.npz")
    assert state.ticks[0] == 2 * 600          # the generation-1 learner taught for a generation: 2 lives of 60 s
    local_states = state_io.load(tmp_path / "local" / "states" / "chain5.npz")[0]
    bus_states = state_io.load(tmp_path / "bus" / "states" / "chain5.npz")[0]
    assert local_states.equals(bus_states)


def _hub():
    endpoint = free_endpoint()
    return zenoh.open(session_config(mode="peer", listen=[endpoint])), endpoint


def _start_controller(endpoint, robot, **kwargs):
    session = zenoh.open(session_config(mode="client", connect=[endpoint]))
    node = ControllerNode(session, robot, **kwargs)
    stop = threading.Event()
    thread = threading.Thread(target=node.run, args=(stop.is_set,), daemon=True)
    thread.start()

    def close():
        stop.set()
        thread.join(timeout=5)
        node.close()
        session.close()
    return node, close


def _wait(condition, timeout, what):
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.01)
    return time.monotonic()


def _brain(session, robot):
    return state_io.from_bytes(get_brain(session, topic(robot_prefix(robot), "brain")))[0]


def test_controller_node_brain_get_and_set_between_ticks_and_rejects_bad_states():
    hub, endpoint = _hub()
    node, close = _start_controller(endpoint, "a0/r1", lockstep=False)
    try:
        key = topic(robot_prefix("a0/r1"), "brain")
        before = get_brain(hub, key)
        state = state_io.from_bytes(before)[0]
        for bad in (b"not an archive", before[:-10]):
            with pytest.raises(BrainServiceError):
                set_brain(hub, key, bad)
        assert _brain(hub, "a0/r1").equals(state)                 # untouched
        state.w[0, 0, 1] = 7.5
        from controller.network import dancer_network
        from controller.params import BrainParams
        assert set_brain(hub, key, state_io.to_bytes(state, dancer_network(), BrainParams()))["ok"] is True
        assert _brain(hub, "a0/r1").w[0, 0, 1] == 7.5
        other = state_io.to_bytes(state, dancer_network(), BrainParams(tau_c=3.0))
        with pytest.raises(BrainServiceError, match="parameters differ"):
            set_brain(hub, key, other)
        assert _brain(hub, "a0/r1").w[0, 0, 1] == 7.5
    finally:
        close()
        hub.close()


def test_stale_ir_pauses_learning_and_zeroes_the_wheels_then_resumes():
    hub, endpoint = _hub()
    node, close = _start_controller(endpoint, "a0/r0", lockstep=False, stale_s=0.3)
    wheels = []
    sub = hub.declare_subscriber(topic(robot_prefix("a0/r0"), "wheels"),
                                 lambda s: wheels.append(m.decode(s.payload.to_bytes()).values))
    token = hub.liveliness().declare_token(alive_key("robot", "a0/r0"))
    ir = hub.declare_publisher(topic(robot_prefix("a0/r0"), "ir"))
    try:
        def feed(n):
            for k in range(n):
                ir.put(m.encode(m.IR, k, 0.0, [67, 67, 400, 500, 67, 67, 67, 67]))
                time.sleep(0.01)
        feed(30)
        _wait(lambda: node.ticks >= 30, 5, "30 ticks")
        stopped = time.monotonic()
        paused_at = _wait(lambda: node.paused is not None, 3, "the pause")
        assert 0.25 < paused_at - stopped < 1.0, paused_at - stopped
        assert "no IR" in node.paused
        _wait(lambda: wheels and wheels[-1] == (0, 0), 2, "a zero wheel command")
        ticks, state = node.ticks, _brain(hub, "a0/r0")
        time.sleep(0.5)
        assert node.ticks == ticks and _brain(hub, "a0/r0").equals(state)     # nothing learned while paused
        feed(5)
        _wait(lambda: node.paused is None and node.ticks == ticks + 5, 3, "the resumption")
    finally:
        token.undeclare()
        sub.undeclare()
        close()
        hub.close()


def test_a_vanished_robot_node_pauses_its_controller_and_a_new_one_resumes_it():
    """The robot node (a simulated world streaming in wall-clock time) is SIGKILLed, then restarted."""
    hub, endpoint = _hub()
    ctx = multiprocessing.get_context("spawn")

    def start_robot():
        p = ctx.Process(target=world_main, args=([endpoint], "world", [0]),
                        kwargs={"stream_period_s": 0.05, "parent": os.getpid()}, daemon=True)
        p.start()
        return p

    node, close = _start_controller(endpoint, "a0/r0", lockstep=False, stale_s=5.0)   # liveliness, not staleness
    robot = start_robot()
    try:
        _wait(lambda: node.ticks >= 20, 30, "20 ticks from the streaming robot node")
        os.kill(robot.pid, signal.SIGKILL)
        killed = time.monotonic()
        paused_at = _wait(lambda: node.paused is not None, 5, "the pause")
        assert "vanished" in node.paused and paused_at - killed < 2.0
        ticks, state = node.ticks, _brain(hub, "a0/r0")
        time.sleep(0.3)
        assert node.ticks == ticks and _brain(hub, "a0/r0").equals(state)
        robot.join(timeout=5)
        robot = start_robot()
        _wait(lambda: node.paused is None and node.ticks > ticks + 10, 30, "the resumption")
        assert _brain(hub, "a0/r0").ticks[0] > state.ticks[0]              # it went on from where it was
    finally:
        robot.terminate()
        robot.join(timeout=10)
        close()
        hub.close()


@pytest.mark.realtime
@pytest.mark.parametrize("victim", ["world", "controller a0/r1"])
def test_a_node_killed_during_a_lockstep_run_pauses_the_run_and_it_resumes(victim):
    config = PairConfig(t_learn_s=45.0)
    log = []
    with BusStack.simulated(1, config.arena_size, step_timeout=2.0) as stack:
        def progress(_, ticks=[0]):
            ticks[0] += 1
            if ticks[0] == 200:                     # mid-episode 2 (episodes are 150 ticks)
                os.kill(stack.processes[victim].pid, signal.SIGKILL)
        runs, finals = run_pairs([7], ["R"], config, progress=progress, rig=stack.rig(log=log.append))
        state = finals.state
        assert not stack.missing_nodes()
    assert any("paused" in line for line in log)
    assert any(f"restarted: {victim}" in line for line in log), log
    assert len(runs[0].episode_success) == 3
    if victim == "world":
        assert state.ticks[0] == 450 or state.ticks[0] == 451   # the learner's state went on intact
    else:
        assert state.ticks[0] == 450 - 50     # back to its last episode-end state: 50 ticks of learning lost
    reference, _ = run_pairs([7], ["R"], config)
    assert runs[0].responses[:1] == reference[0].responses[:1]      # identical up to the fault


def test_latched_da_over_the_bus_is_the_in_process_run():
    """DA latched is the observer's (TaskParams.da_latch): the bus carries what the in-process loop passes."""
    task = dataclasses.replace(PairConfig().task, da_latch=True, repeat_dance_s=None)
    config = PairConfig(t_learn_s=30.0, task=task)
    with BusStack.simulated(1, config.arena_size, step_timeout=2.0) as stack:
        bus, _ = run_pairs([7], ["R"], config, rig=stack.rig(log=lambda _: None))
    alone, _ = run_pairs([7], ["R"], config)
    plain, _ = run_pairs([7], ["R"], dataclasses.replace(config, task=dataclasses.replace(task, da_latch=False)))
    assert alone[0].outcomes and bus[0].responses == alone[0].responses
    assert np.array_equal(bus[0].final_weights, alone[0].final_weights)
    assert not np.array_equal(plain[0].final_weights, alone[0].final_weights)    # the latch was in effect


def test_a_node_runs_on_its_own_from_the_command_line_and_stops_on_sigterm():
    import subprocess
    import sys

    hub, endpoint = _hub()
    seen = []
    sub = hub.liveliness().declare_subscriber("epuck/alive/controller/**", lambda s: seen.append(str(s.kind)))
    proc = subprocess.Popen([sys.executable, "-m", "chains", "node", "controller", "--robot", "lab/epuck-3",
                             "--connect", endpoint], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait(lambda: any("PUT" in k for k in seen), 60, "the controller's liveliness token")
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
        assert proc.returncode == 0, err
        assert json.loads(out.strip().splitlines()[-1]) == {"node": "controller", "stopped": True}
        _wait(lambda: any("DELETE" in k for k in seen), 5, "the token to vanish")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        sub.undeclare()
        hub.close()


def test_the_plain_lab_router_config_parses_and_opens_a_router_on_loopback():
    from pathlib import Path

    from controller.bus.security import load_config

    path = Path(__file__).parent.parent / "hw_configs" / "zenoh" / "router-plain.json5"
    endpoint = free_endpoint()
    config = load_config(path, listen=[endpoint])
    assert json.loads(config.get_json("mode")) == "router"
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    with zenoh.open(config) as router, zenoh.open(session_config(mode="client", connect=[endpoint])) as client:
        got = []
        sub = router.declare_subscriber("epuck/**", lambda s: got.append(s.payload.to_bytes()))
        client.put("epuck/lab/epuck-3/status", b"{}")
        _wait(lambda: got == [b"{}"], 5, "a message through the router")
        sub.undeclare()
