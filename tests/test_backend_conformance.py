"""Every backend runs the same conformance suite (controller/conformance.py, used as the pytest plugin a
third party uses); the registry lists third-party backends beside ours without letting them break our tests."""
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from controller import backends

pytest_plugins = ["controller.conformance"]
DOCS = Path(__file__).resolve().parent.parent / "docs"

def emulated(model="e-puck1", n=2):
    from firmware_bridge.emulators.emulator import Epuck1Emulator

    emulators = [Epuck1Emulator(seed=i, model=model) for i in range(n)]

    def stop_all():
        for e in emulators:
            e.stop()
    return backends.create(model.replace("-", ""), ports=[e.port for e in emulators], on_close=stop_all)


def can_emulated(n=2):
    from firmware_bridge.emulators.can_emulator import CanEpuck2Emulator, unique_channel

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


# our backends by registry name (a variant after the name: "epuck1-emulated" is epuck1 on emulators)
FACTORIES = {
    "bus-remote": bus_remote,
    "epuck1-emulated": lambda: emulated("e-puck1"),
    "epuck2-emulated": lambda: emulated("e-puck2"),
    "epuck2-can-emulated": can_emulated,
    "sim": lambda: backends.create("sim", n_arenas=2, robots_per_arena=2, seed=3),
    "sim-single": lambda: backends.create("sim", n_arenas=1, robots_per_arena=1, seed=4),
}


@pytest.fixture(params=sorted(FACTORIES))
def backend_factory(request):
    return FACTORIES[request.param]


def test_conformance(conformance_check, backend_factory):
    conformance_check(backend_factory)


def test_every_one_of_our_backends_has_a_factory_here():
    assert backends.builtin() == ["epuck1", "epuck2", "epuck2-can", "sim"]
    for name in backends.builtin():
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
    from firmware_bridge.emulators.emulator import Epuck1Emulator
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
    with pytest.raises(ValueError, match="unknown backend 'nope'; available: .*epuck1, epuck2, epuck2-can.*sim"):
        backends.create("nope")


def test_the_sim_backend_through_the_registry_is_the_experiments_world():
    """create("sim", ...) with the pair experiment's arena size and per-run seeds gives the world make_world
    builds: the same readings and poses, call for call."""
    from sim_backend.backend import SimBackend

    seeds, size = [3, 4, 5], (2.0, 2.0)
    direct = SimBackend(n_arenas=3, robots_per_arena=2, arena_size=size, arena_seeds=seeds)
    registered = backends.create("sim", n_arenas=3, robots_per_arena=2, arena_size=size, arena_seeds=seeds)
    for b in (direct, registered):
        for robot in range(b.n_robots):
            b.place(robot, (0.9 + 0.2 * (robot % 2), 1.0, np.pi * (robot % 2)))
    for k in range(10):
        for b in (direct, registered):
            b.set_wheel_speeds(np.tile([200.0 + k, 300.0], (6, 1)))
            b.advance(0.1)
        assert np.array_equal(direct.read_proximity(), registered.read_proximity())
    assert np.array_equal(direct.poses(), registered.poses())


# ---- third-party backends beside ours ------------------------------------------------------------
THIRD_PARTY = {
    "fake_backends.py": """
        from sim_backend.backend import SimBackend

        class Failing(SimBackend):
            name = "failing"

            def read_proximity(self):
                return super().read_proximity().astype(float)      # breaks the contract (int32)

        class NotABackend:
            pass
    """,
    "fake_backends-1.0.dist-info/METADATA": "Metadata-Version: 2.1\nName: fake-backends\nVersion: 1.0\n",
    "fake_backends-1.0.dist-info/entry_points.txt": """
        [epuck_transmission.backends]
        broken = no_such_module_for_the_test:Backend
        failing = fake_backends:Failing
        not-a-backend = fake_backends:NotABackend
        sim = fake_backends:Failing
    """,
}


@pytest.fixture
def third_party(tmp_path, monkeypatch):
    """A third-party distribution installed beside ours (a dist-info on sys.path), with a broken, a
    failing, a wrong and a name-stealing entry point."""
    for name, text in THIRD_PARTY.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(textwrap.dedent(text).lstrip())
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_third_party_entry_points_are_listed_but_only_fail_when_asked_for(third_party):
    assert backends.available() == ["broken", "epuck1", "epuck2", "epuck2-can", "failing", "not-a-backend", "sim"]
    assert backends.builtin() == ["epuck1", "epuck2", "epuck2-can", "sim"]
    with pytest.raises(backends.BackendLoadError, match=r"backend 'broken' \(entry point no_such_module_for_the_test:"
                                                         r"Backend of fake-backends\) cannot be imported: "
                                                         r"ModuleNotFoundError"):
        backends.create("broken")
    with pytest.raises(backends.BackendLoadError, match="'not-a-backend' .* is not a controller.backend.Backend"):
        backends.backend_class("not-a-backend")
    from sim_backend.backend import SimBackend
    assert backends.backend_class("sim") is SimBackend          # ours wins a name clash
    assert backends.backend_class("failing").__name__ == "Failing"


def _pytest(*args, cwd, pythonpath=()):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([*map(str, pythonpath), os.getcwd()])}
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=240)


def test_our_suite_ignores_a_failing_third_party_backend(third_party):
    here = Path(__file__).resolve()
    run = _pytest(str(here), "-v", "-k", "(check_declarations and sim-single) or factory_here or unknown_backend",
                  cwd=here.parent.parent, pythonpath=[third_party])
    assert run.returncode == 0 and re.search(r"\b3 passed", run.stdout), run.stdout + run.stderr
    assert "failing" not in run.stdout and "broken" not in run.stdout


def test_the_documented_plugin_example_passes_a_good_backend_and_fails_a_bad_one(tmp_path):
    """docs/backends.md's example, verbatim, run by pytest against a conforming and a non-conforming backend."""
    text = (DOCS / "backends.md").read_text()
    example = text.split("```python\n", 1)[1].split("```", 1)[0]
    (tmp_path / "test_my_backend.py").write_text(example)
    results = {}
    for name, read in (("good", "super().read_proximity()"), ("bad", "super().read_proximity().astype(float)")):
        (tmp_path / "my_package.py").write_text(textwrap.dedent(f"""
            from sim_backend.backend import SimBackend

            class MyBackend(SimBackend):
                name = "mine"

                def __init__(self, n_robots):
                    super().__init__(n_arenas=1, robots_per_arena=n_robots)

                def read_proximity(self):
                    return {read}
        """))
        results[name] = _pytest("test_my_backend.py", cwd=tmp_path, pythonpath=[tmp_path])
    good, bad = results["good"], results["bad"]
    assert good.returncode == 0 and re.search(r"\b8 passed", good.stdout), good.stdout + good.stderr
    assert bad.returncode == 1 and "FAILED test_my_backend.py::test_conformance[check_proximity]" in bad.stdout, \
        bad.stdout + bad.stderr
