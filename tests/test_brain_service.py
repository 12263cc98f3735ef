"""Virtual agent replacement over Zenoh (loopback only, multicast scouting off, explicit endpoints)."""
import socket
import threading
import time

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")

from controller.brain import Brain  # noqa: E402
from controller.bus.session import BrainService, BrainServiceError, brain_key, get_brain, session_config, set_brain  # noqa: E402
from controller.state_io import from_bytes  # noqa: E402


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def controller_and_client():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    robot_side = zenoh.open(session_config(listen=[endpoint]))
    client = zenoh.open(session_config(connect=[endpoint]))
    brain = Brain(seeds=[1])
    service = BrainService(robot_side, brain_key("a0", "r1"), brain)
    ticking = threading.Event()
    stop = threading.Event()

    def loop():                       # the controller: ticks the brain, serves queries between ticks
        k = 0
        while not stop.is_set():
            if ticking.is_set():
                brain.tick(np.array([k % 10 < 5]), np.array([1.0 if k % 30 == 0 else 0.0]))
                k += 1
            service.serve_pending()
            time.sleep(0.001)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    time.sleep(0.1)                   # (get/set also wait for the route themselves)
    try:
        yield brain, client, ticking, endpoint
    finally:
        stop.set()
        thread.join(timeout=5)
        service.close()
        client.close()
        robot_side.close()


def test_get_and_set_a_running_brain(controller_and_client):
    brain, client, ticking, _ = controller_and_client
    key = brain_key("a0", "r1")
    ticking.set()
    time.sleep(0.2)
    outgoing, *_ = from_bytes(get_brain(client, key))           # read back the outgoing agent
    assert outgoing.n_agents == 1 and outgoing.ticks[0] > 0
    donor = Brain(seeds=[99])
    for k in range(300):
        donor.tick(np.array([k % 10 < 5]), np.array([1.0 if k % 17 == 0 else 0.0]))
    ticking.clear()
    time.sleep(0.05)
    answer = set_brain(client, key, donor.to_bytes())
    assert answer == {"ok": True, "ticks": 300}
    assert brain.state.equals(donor.state)                       # applied whole, between ticks
    ticking.set()
    time.sleep(0.1)
    assert brain.state.ticks[0] > 300                            # and it runs on from there


def test_a_malformed_state_is_refused_and_the_brain_untouched(controller_and_client):
    brain, client, ticking, _ = controller_and_client
    key = brain_key("a0", "r1")
    before = brain.snapshot()
    with pytest.raises(BrainServiceError, match="not a neural-state archive"):
        set_brain(client, key, b"garbage")
    other = Brain(seeds=[2], params=brain.params.replace(tau_c=3.0))
    with pytest.raises(BrainServiceError, match="parameters differ"):
        set_brain(client, key, other.to_bytes())
    assert brain.state.equals(before)


def test_no_service_is_a_clear_error():
    with zenoh.open(session_config()) as lonely:
        with pytest.raises(BrainServiceError, match="nothing answered on"):
            get_brain(lonely, brain_key("a9", "r9"), timeout=0.5)


def test_brain_cli_get_and_set(controller_and_client, tmp_path):
    from chains.cli import main
    brain, client, ticking, endpoint = controller_and_client
    out = tmp_path / "brain.npz"
    assert main(["brain", "get", "epuck/a0/r1/brain", str(out), "--connect", endpoint]) == 0
    assert out.stat().st_size > 500
    assert main(["brain", "set", "epuck/a0/r1/brain", str(out), "--connect", endpoint]) == 0
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"nope")
    with pytest.raises(SystemExit, match="not a neural-state archive"):
        main(["brain", "set", "epuck/a0/r1/brain", str(bad), "--connect", endpoint])


def test_a_zip_bomb_set_is_refused_unread_and_the_brain_untouched(controller_and_client):
    """780 KB on the wire that would unpack to 800 MB: refused from the declared sizes, in milliseconds."""
    import tracemalloc

    from tests.zip_bomb import bomb_archive
    brain, client, ticking, _ = controller_and_client
    key = brain_key("a0", "r1")
    get_brain(client, key)                                       # the route is up
    before = brain.snapshot()
    bomb = bomb_archive(brain.to_bytes())
    tracemalloc.start()
    start = time.monotonic()
    try:
        with pytest.raises(BrainServiceError, match=r"brain set on epuck/a0/r1/brain: members unpack to 838\d+ bytes"):
            set_brain(client, key, bomb)
        elapsed, (_, peak) = time.monotonic() - start, tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert elapsed < 2.0 and peak < 32 * 2**20, (elapsed, peak)     # the controller runs in this process
    assert brain.state.equals(before)


def cli_error(argv) -> str:
    """The one-line error `python -m chains brain ...` exits with (SystemExit with a message, no traceback)."""
    from chains.cli import main
    with pytest.raises(SystemExit) as err:
        main(argv)
    message = str(err.value.code)
    assert message.startswith("error: ") and "\n" not in message and " at /" not in message, message
    return message


def test_brain_cli_refuses_a_wildcard_and_leaves_every_brain_untouched(controller_and_client, tmp_path):
    brain, client, ticking, endpoint = controller_and_client
    before = brain.snapshot()
    donor = tmp_path / "donor.npz"
    Brain(seeds=[99]).save(donor)
    for key in ("epuck/a0/*/brain", "epuck/**/brain", "epuck/a0/r$*/brain", "epuck/**"):
        for action, file in (("set", donor), ("get", tmp_path / "out.npz")):
            message = cli_error(["brain", action, key, str(file), "--connect", endpoint])
            assert "is a wildcard: name one robot's brain" in message
    assert brain.state.equals(before) and not (tmp_path / "out.npz").exists()


@pytest.mark.parametrize("key, why", [
    ("epuck/a0//brain", "is not a valid key expression: Invalid Key Expr"),
    ("epuck/a0/r1/brain/", "is not a valid key expression"),
    ("", "is not a valid key expression"),
    ("epuck/a0/r1/ir", "is not a brain key"),
])
def test_brain_cli_refuses_a_bad_key_in_one_line(tmp_path, key, why):
    assert why in cli_error(["brain", "get", key, str(tmp_path / "x.npz"), "--connect", "tcp/127.0.0.1:9"])


def test_brain_cli_get_to_an_unwritable_path_is_one_line(controller_and_client, tmp_path):
    brain, client, ticking, endpoint = controller_and_client
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert "cannot write" in cli_error(["brain", "get", "epuck/a0/r1/brain", str(blocker / "x.npz"),
                                        "--connect", endpoint])
    assert "it is a directory" in cli_error(["brain", "get", "epuck/a0/r1/brain", str(tmp_path),
                                             "--connect", endpoint])
    assert "--timeout must be a positive" in cli_error(["brain", "get", "epuck/a0/r1/brain", str(tmp_path / "y"),
                                                        "--connect", endpoint, "--timeout", "nan"])
    assert "cannot connect" in cli_error(["brain", "get", "epuck/a0/r1/brain", str(tmp_path / "y"),
                                          "--connect", "nonsense"])
