"""Every backend runs the same conformance suite (controller/conformance.py)."""
import numpy as np
import pytest

from controller import backends
from controller.conformance import CHECKS

def emulated(model="e-puck1", n=2):
    from firmware_bridge.emulator import Epuck1Emulator

    emulators = [Epuck1Emulator(seed=i, model=model) for i in range(n)]

    def stop_all():
        for e in emulators:
            e.stop()
    return backends.create(model.replace("-", ""), ports=[e.port for e in emulators], on_close=stop_all)


def can_emulated(n=2):
    from firmware_bridge.can_emulator import CanEpuck2Emulator, unique_channel

    channel = unique_channel()
    emulators = [CanEpuck2Emulator(channel, node_id=42 + i, seed=i) for i in range(n)]

    def stop_all():
        for e in emulators:
            e.stop()
    return backends.create("epuck2-can", node_ids=[e.node_id for e in emulators], interface="virtual",
                           channel=channel, ignore_config=True, on_close=stop_all)


def bus_remote():
    """A simulator served by a robot node; the backend under test reaches it over loopback Zenoh."""
    import socket

    import zenoh

    from controller.bus.session import session_config
    from controller.bus.remote import BusBackend, RobotNode

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    node_session = zenoh.open(session_config(listen=[endpoint]))
    node = RobotNode(node_session, backends.create("sim", n_arenas=2, robots_per_arena=2, seed=3), "lab0")
    client = zenoh.open(session_config(connect=[endpoint]))
    backend = BusBackend(client, "lab0")              # waits for the node to answer

    def close_all(original=backend.close, done=[]):
        if done:
            return
        done.append(True)
        original()
        node.close()
        client.close()
        node_session.close()
    backend.close = close_all
    return backend


FACTORIES = {
    "bus-remote": bus_remote,
    "epuck1-emulated": lambda: emulated("e-puck1"),
    "epuck2-emulated": lambda: emulated("e-puck2"),
    "epuck2-can-emulated": can_emulated,
    "sim": lambda: backends.create("sim", n_arenas=2, robots_per_arena=2, seed=3),
    "sim-single": lambda: backends.create("sim", n_arenas=1, robots_per_arena=1, seed=4),
}


@pytest.mark.parametrize("check", CHECKS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("backend", sorted(FACTORIES))
def test_conformance(backend, check):
    check(FACTORIES[backend])


def test_every_registered_backend_has_a_factory_here():
    for name in backends.available():
        assert any(factory == name or factory.startswith(name + "-") for factory in FACTORIES), name


def test_the_bus_carries_exactly_what_the_in_process_path_passes():
    """Same calls on the simulator directly and through a robot node: the same readings and poses."""
    direct, remote = FACTORIES["sim"](), bus_remote()
    try:
        for k in range(15):
            speeds = np.tile([[300 + 10 * k, 500 - 10 * k]], (4, 1))
            for b in (direct, remote):
                b.set_wheel_speeds(speeds)
                b.advance(0.1)
            assert np.array_equal(direct.read_proximity(), remote.read_proximity())
        assert np.array_equal(direct.poses(), remote.poses()) and direct.time() == remote.time()
    finally:
        direct.close()
        remote.close()


def test_the_emulated_robot_moves_and_stops():
    from firmware_bridge.emulator import Epuck1Emulator
    emu = Epuck1Emulator(seed=1)
    b = backends.create("epuck1", ports=[emu.port], on_close=emu.stop)
    try:
        assert "Version" in b.firmware[0]
        b.set_wheel_speeds([[500, 500]])
        b.advance(0.5)
        assert emu.body.poses()[0, 0] > 0.52          # drove forward about 3 cm
        b.stop()
        b.read_proximity()       # a round trip: the binary speed command (no reply) has been processed
        assert emu.speeds.tolist() == [0.0, 0.0]
    finally:
        b.close()
    assert emu.speeds.tolist() == [0.0, 0.0]


def test_unknown_backend_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown backend .nope.; available: epuck1, epuck2, epuck2-can, sim"):
        backends.create("nope")
