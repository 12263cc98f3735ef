"""Every backend runs the same conformance suite (controller/conformance.py)."""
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


FACTORIES = {
    "epuck1-emulated": lambda: emulated("e-puck1"),
    "epuck2-emulated": lambda: emulated("e-puck2"),
    "sim": lambda: backends.create("sim", n_arenas=2, robots_per_arena=2, seed=3),
    "sim-single": lambda: backends.create("sim", n_arenas=1, robots_per_arena=1, seed=4),
}


@pytest.mark.parametrize("check", CHECKS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("backend", sorted(FACTORIES))
def test_conformance(backend, check):
    check(FACTORIES[backend])


def test_every_registered_backend_has_a_factory_here():
    assert set(backends.available()) <= {name.split("-")[0] for name in FACTORIES}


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
    with pytest.raises(ValueError, match="unknown backend .nope.; available: epuck1, epuck2, sim"):
        backends.create("nope")
