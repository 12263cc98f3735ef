"""The secured lab bus over loopback: TLS + user/password + access control (docs/bus-security.md).

The router is the shipped example config (hw_configs/zenoh/router.json5) run by
``python -m controller.bus.security router`` in its own process, with test
certificates (made with the openssl CLI) and random passwords in a tmp dir;
only its listen endpoint is changed to a free loopback port. Multicast scouting
is off everywhere.
"""
import json
import secrets
import shutil
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")

from controller.brain import Brain  # noqa: E402
from controller.bus.session import BrainService, BrainServiceError, brain_key, get_brain, session_config, set_brain  # noqa: E402
from controller.bus.security import (  # noqa: E402
    RobotNodeUser, SecurityConfigError, bus_acl, client_config, lab_acl, load_config, router_config,
    write_router_config)
from controller.state_io import from_bytes  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "hw_configs" / "zenoh"
OPENSSL = shutil.which("openssl")
needs_openssl = pytest.mark.skipif(OPENSSL is None, reason="the openssl CLI is not installed: it makes the test certificates")
USERS = ("experiment", "controller", "observer", "tracker", "camera", "lab")
OTHER_NODE = "bench"      # a second robot node's user (not in the shipped ACL: a router of its own below)
BRAIN = brain_key("lab", "epuck-3")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def openssl(*args, cwd):
    subprocess.run([OPENSSL, *args], cwd=cwd, check=True, capture_output=True, timeout=30)


def make_cert(d: Path, name: str, ca: str, cn: str, ext: str) -> None:
    """An EC P-256 certificate signed by ``ca``; the extensions file makes it X.509 v3 (rustls refuses v1)."""
    (d / f"{name}.ext").write_text(ext + "\n")
    openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes", "-keyout", f"{name}.key",
            "-out", f"{name}.csr", "-subj", f"/CN={cn}", cwd=d)
    openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.crt", "-CAkey", f"{ca}.key", "-CAcreateserial",
            "-out", f"{name}.crt", "-days", "2", "-extfile", f"{name}.ext", cwd=d)


def make_ca(d: Path, name: str) -> None:
    openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes", "-keyout",
            f"{name}.key", "-out", f"{name}.crt", "-days", "2", "-subj", f"/CN={name}", cwd=d)


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """The example router, in its own process, with the files it names laid out next to a copy of it."""
    if OPENSSL is None:
        pytest.skip("the openssl CLI is not installed: it makes the test certificates")
    d = tmp_path_factory.mktemp("lab")
    certs = d / "certs"
    certs.mkdir()
    make_ca(certs, "ca")
    make_ca(certs, "other-ca")                       # a CA the router does not use
    make_cert(certs, "router", "ca", "localhost", "subjectAltName=DNS:localhost,IP:127.0.0.1")
    make_cert(certs, "client", "ca", "lab", "basicConstraints=CA:FALSE")   # for mutual TLS
    passwords = {u: secrets.token_urlsafe(16) for u in (*USERS, OTHER_NODE)}
    (d / "credentials.txt").write_text("".join(f"{u}:{p}\n" for u, p in passwords.items()))
    shutil.copy(EXAMPLE / "router.json5", d / "router.json5")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    with router_process(d / "router.json5", "--listen", endpoint) as log:
        yield {"dir": d, "certs": certs, "endpoint": endpoint, "passwords": passwords, "log": log}


@contextmanager
def router_process(config, *args):
    """``python -m controller.bus.security router --config CONFIG ARGS`` in its own process while the block
    runs (yields its log); then SIGTERM, and it must exit 0 (it closes its session)."""
    router = subprocess.Popen([sys.executable, "-m", "controller.bus.security", "router", "--config", str(config),
                               *args], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ready, log = threading.Event(), []

    def drain():                                     # read all its output (zenoh logs to stdout) so it never blocks
        for line in router.stdout:
            log.append(line)
            if line.startswith("router "):
                ready.set()

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        if not ready.wait(20):
            pytest.fail(f"the router did not start: {''.join(log)[-2000:]}")
        yield log
    finally:
        if router.poll() is None:
            router.terminate()
            try:
                router.wait(timeout=10)
            except subprocess.TimeoutExpired:
                router.kill()
                router.wait(timeout=5)
        reader.join(timeout=5)
        router.stdout.close()
    assert router.returncode == 0, f"the router exited with {router.returncode}: {''.join(log)[-2000:]}"


@pytest.fixture
def open_client(lab):
    """Open clients of the lab router; every session opened here is closed after the test."""
    sessions = []

    def connect(user, password=None, ca="ca", endpoint=None):
        config = client_config([endpoint or lab["endpoint"]], user, password or lab["passwords"][user],
                               lab["certs"] / f"{ca}.crt")
        session = zenoh.open(config)
        sessions.append(session)
        return session

    yield connect
    for session in reversed(sessions):
        session.close()


class Controller:
    """A brain service on a controller session, served from its own loop as the real controller does."""

    def __init__(self, session, key=BRAIN):
        self.brain = Brain(seeds=[1])
        self.service = BrainService(session, key, self.brain)
        self.served = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self):
        while not self._stop.is_set():
            self.served += self.service.serve_pending()
            time.sleep(0.001)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=5)
        self.service.close()


@pytest.fixture
def controller(open_client):
    c = Controller(open_client("controller"))
    yield c
    c.close()


def donor_state() -> bytes:
    donor = Brain(seeds=[99])
    for k in range(50):
        donor.tick(np.array([k % 10 < 5]), np.array([1.0 if k % 17 == 0 else 0.0]))
    return donor.to_bytes()


def test_only_the_experiment_user_may_set_a_brain(lab, open_client, controller):
    experiment = open_client("experiment")
    outgoing, *_ = from_bytes(get_brain(experiment, BRAIN))          # the route is up: the experiment can get
    assert outgoing.equals(controller.brain.state)
    time.sleep(0.3)          # a query first_reply re-sent while the route came up may still be answered now
    before, served = controller.brain.snapshot(), controller.served
    data = donor_state()
    for intruder in ("lab", "observer", "tracker", "camera", "controller"):   # logged in, but may not query brains
        session = open_client(intruder)
        with pytest.raises(BrainServiceError):
            set_brain(session, BRAIN, data, timeout=0.5)
        with pytest.raises(BrainServiceError):
            get_brain(session, BRAIN, timeout=0.3)
    time.sleep(0.1)
    assert controller.served == served, "an unauthorised query reached the brain service"
    assert controller.service.replaced == 0 and controller.brain.state.equals(before)

    assert set_brain(experiment, BRAIN, data) == {"ok": True, "ticks": 50}   # the experiment's set works
    assert controller.service.replaced == 1
    assert controller.brain.state.equals(from_bytes(data)[0])


def test_nobody_but_the_controller_can_serve_a_brain(lab, open_client, controller):
    impostor = open_client("lab")
    fake = impostor.declare_queryable(BRAIN, lambda q: (q.reply(BRAIN, b"fake state"), q.drop()))
    try:
        experiment = open_client("experiment")
        get_brain(experiment, BRAIN)                                  # the real service is reachable
        time.sleep(0.2)
        every = experiment.get(BRAIN, timeout=1.0, consolidation=zenoh.ConsolidationMode.NONE)   # no merging by key
        replies = [r.ok.payload.to_bytes() for r in every if r.ok is not None]
        assert len(replies) == 1 and b"fake state" not in replies
        from_bytes(replies[0])                                        # a real neural-state archive
    finally:
        fake.undeclare()


@pytest.mark.parametrize("user, password, ca", [
    ("experiment", "wrong-password", "ca"),
    ("stranger", "any-password", "ca"),               # not in the dictionary
    ("experiment", None, "other-ca"),                 # right password, but the client does not trust the router's CA
])
def test_a_bad_login_or_an_untrusted_router_is_refused(lab, open_client, user, password, ca):
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        open_client(user, password or lab["passwords"][user], ca=ca)


def test_a_client_without_credentials_is_refused(lab):
    config = session_config("client", connect=[lab["endpoint"]])
    config.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(lab["certs"] / "ca.crt")))
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(config).close()
    config = session_config("client", connect=[lab["endpoint"].replace("tls/", "tcp/")])   # plain TCP to the TLS port
    config.insert_json5("connect/timeout_ms", "1000")
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(config).close()


def test_the_right_login_opens(lab, open_client):
    session = open_client("experiment")
    assert len(list(session.info.routers_zid())) == 1


def collect(session, key, into):
    return session.declare_subscriber(key, lambda s: into.append((str(s.key_expr), s.payload.to_bytes())))


def send_until_received(sender, key, payload, received, deadline, what):
    """Put ``payload`` on ``key`` again and again until it is in ``received`` (the route comes up)."""
    while (key, payload) not in received:
        assert time.monotonic() < deadline, f"{what} never arrived: {received}"
        sender.put(key, payload)
        time.sleep(0.05)


def wait_for(received, wanted, deadline, what):
    while not set(wanted) <= set(received):
        assert time.monotonic() < deadline, f"{what} never arrived: {received}"
        time.sleep(0.02)


def test_only_the_robot_node_publishes_ir(lab, open_client):
    controller = open_client("controller")
    received = []
    subs = [collect(controller, "epuck/lab/*/ir", received),      # what the controller may subscribe to
            collect(controller, "epuck/lab/*/da", received)]
    try:
        node, observer = open_client("lab"), open_client("observer")
        forgers = [open_client(u) for u in ("observer", "tracker", "camera", "experiment", "controller")]
        deadline = time.monotonic() + 5
        send_until_received(node, "epuck/lab/epuck-3/ir", b"own ir 3", received, deadline, "the robot node's IR")
        for forger in forgers:
            forger.put("epuck/lab/epuck-3/ir", b"forged")
        observer.put("epuck/lab/epuck-3/da", b"observer da")          # the observer may publish dopamine
        node.put("epuck/lab/epuck-7/ir", b"last")
        wait_for(received, [("epuck/lab/epuck-3/da", b"observer da"), ("epuck/lab/epuck-7/ir", b"last")], deadline,
                 "a legitimate message")
        time.sleep(0.1)
        assert b"forged" not in {p for _, p in received}, received
    finally:
        for sub in subs:
            sub.undeclare()


def test_only_the_controller_and_the_experiment_drive_wheels(lab, open_client):
    node, wide, controller, experiment = (open_client(u) for u in ("lab", "lab", "controller", "experiment"))
    got, got_wide = [], []
    subs = [collect(node, "epuck/lab/epuck-7/wheels", got),
            collect(wide, "epuck/lab/**", got_wide)]      # wider than its robots' wheels: refused as a whole
    try:
        deadline = time.monotonic() + 5
        send_until_received(controller, "epuck/lab/epuck-7/wheels", b"w7", got, deadline, "the controller's wheels")
        for forger in ("lab", "observer", "tracker", "camera"):
            open_client(forger).put("epuck/lab/epuck-7/wheels", b"forged")
        node.put("epuck/lab/epuck-3/ir", b"ir 3")
        experiment.put("epuck/lab/epuck-7/wheels", b"homing")       # the experiment drives the robots home
        wait_for(got, [("epuck/lab/epuck-7/wheels", b"homing")], deadline, "the experiment's homing wheels")
        time.sleep(0.1)
        assert b"forged" not in {p for _, p in got} and got_wide == [], (got, got_wide)
    finally:
        for s in subs:
            s.undeclare()


def test_a_robot_node_publishes_only_the_ir_of_the_robots_it_serves(lab, open_client):
    """Two robot nodes (one robot each, e.g. one Bluetooth PC per robot): neither can forge the other's IR
    nor hear the other's wheels."""
    d, certs = lab["dir"], lab["certs"]
    endpoint = f"tls/127.0.0.1:{free_port()}"
    acl = bus_acl([RobotNodeUser("lab", ("lab/epuck-3",)), RobotNodeUser(OTHER_NODE, ("lab/epuck-7",))])
    with zenoh.open(router_config([endpoint], certs / "router.crt", certs / "router.key", d / "credentials.txt", acl)):
        controller, node3, node7 = (open_client(u, endpoint=endpoint) for u in ("controller", "lab", OTHER_NODE))
        ir, wheels7 = [], []
        subs = [collect(controller, "epuck/lab/*/ir", ir), collect(node7, "epuck/lab/epuck-3/wheels", wheels7)]
        try:
            deadline = time.monotonic() + 5
            send_until_received(node7, "epuck/lab/epuck-7/ir", b"own 7", ir, deadline, "node 7's own IR")
            node7.put("epuck/lab/epuck-3/ir", b"forged by node 7")
            controller.put("epuck/lab/epuck-3/wheels", b"w3")
            node3.put("epuck/lab/epuck-3/ir", b"own 3")
            wait_for(ir, [("epuck/lab/epuck-3/ir", b"own 3")], deadline, "node 3's own IR")
            time.sleep(0.1)
            assert b"forged by node 7" not in {p for _, p in ir} and wheels7 == [], (ir, wheels7)
        finally:
            for sub in subs:
                sub.undeclare()


def test_without_access_control_the_intruder_would_succeed(lab, open_client):
    """Control: the same router without its access_control lets a robot set a brain (so the tests above can fail)."""
    d, certs = lab["dir"], lab["certs"]
    endpoint = f"tls/127.0.0.1:{free_port()}"
    with zenoh.open(router_config([endpoint], certs / "router.crt", certs / "router.key", d / "credentials.txt",
                                  acl=None)):
        c = Controller(open_client("controller", endpoint=endpoint))
        try:
            answer = set_brain(open_client("lab", endpoint=endpoint), BRAIN, donor_state())
            assert answer["ok"] and c.service.replaced == 1
        finally:
            c.close()


def test_mutual_tls_requires_a_client_certificate(lab):
    d, certs = lab["dir"], lab["certs"]
    endpoint = f"tls/127.0.0.1:{free_port()}"
    password = lab["passwords"]["lab"]
    with zenoh.open(router_config([endpoint], certs / "router.crt", certs / "router.key", d / "credentials.txt",
                                  acl=lab_acl("lab", ["epuck-3", "epuck-7"]), client_ca=certs / "ca.crt")):
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            zenoh.open(client_config([endpoint], "lab", password, certs / "ca.crt")).close()
        with zenoh.open(client_config([endpoint], "lab", password, certs / "ca.crt",
                                      certificate=certs / "client.crt", private_key=certs / "client.key")) as s:
            assert len(list(s.info.routers_zid())) == 1


def normalized_acl(acl) -> dict:
    """An access_control section as zenoh reads it back (absent subject properties become null)."""
    c = zenoh.Config()
    c.insert_json5("access_control", json.dumps(acl))
    return json.loads(c.get_json("access_control"))


def test_the_example_configs_parse_and_match_the_generator(tmp_path):
    router = zenoh.Config.from_file(str(EXAMPLE / "router.json5"))
    acl = json.loads(router.get_json("access_control"))
    assert acl == normalized_acl(lab_acl("lab", ["epuck-3", "epuck-7"]))
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert json.loads(router.get_json("listen/endpoints"))[0].startswith("tls/")
    assert json.loads(router.get_json("scouting/multicast/enabled")) is False
    client = zenoh.Config.from_file(str(EXAMPLE / "client.json5"))
    assert json.loads(client.get_json("mode")) == "client"
    assert json.loads(client.get_json("transport/auth/usrpwd/user")) == "lab"
    users = [line.split(":", 1)[0] for line in (EXAMPLE / "credentials.example.txt").read_text().splitlines() if line]
    assert sorted(users) == sorted(USERS)
    # the loader takes relative paths relative to the file; the writer makes loadable configs for other labs
    loaded = load_config(EXAMPLE / "router.json5", listen=["tls/127.0.0.1:7999"])
    assert json.loads(loaded.get_json("transport/link/tls/listen_certificate")) == str(EXAMPLE / "certs" / "router.crt")
    assert json.loads(loaded.get_json("listen/endpoints")) == ["tls/127.0.0.1:7999"]
    written = load_config(write_router_config(tmp_path / "r.json5", lab_acl("arena2", ["r1", "r2", "r3"])))
    assert len(json.loads(written.get_json("access_control"))["subjects"]) == len(USERS)


@pytest.mark.parametrize("call, why", [
    (lambda: lab_acl("lab", ["epuck/3"]), "robot id"),
    (lambda: lab_acl("lab", ["r1"], robot_node="experiment"), "distinct"),
    (lambda: lab_acl("lab", []), "at least one robot"),
    (lambda: bus_acl([RobotNodeUser("n", ("r1",))]), "arena/robot"),
    (lambda: bus_acl([RobotNodeUser("n", ("a/r1",)), RobotNodeUser("m", ("a/r1",))]), "served by two robot nodes"),
    (lambda: router_config(["tcp/127.0.0.1:7447"], "x", "y", "z", None), "tls/"),
    (lambda: router_config(["tls/127.0.0.1:7447"], "/nonexistent.crt", "y", "z", None), "no such file"),
])
def test_unusable_settings_are_refused_clearly(call, why):
    with pytest.raises(SecurityConfigError, match=why):
        call()


def test_lab_files_writes_a_loadable_router_config_and_a_client_config_per_user(tmp_path, capsys):
    from controller.bus.security import main, world_acl
    out = tmp_path / "sim"
    assert main(["lab-files", "--world", "2", "--connect", "tls/127.0.0.1:7447", "--out", str(out)]) == 0
    router = load_config(out / "router.json5")
    assert json.loads(router.get_json("access_control")) == normalized_acl(world_acl(2))
    users = sorted(p.stem for p in (out / "clients").iterdir())
    assert users == sorted(["experiment", "controller", "observer", "tracker", "camera", "world"])
    passwords = dict(line.split(":", 1) for line in (out / "credentials.txt").read_text().splitlines())
    client = load_config(out / "clients" / "world.json5")
    assert json.loads(client.get_json("transport/auth/usrpwd/password")) == passwords["world"]
    assert len(set(passwords.values())) == len(users)                  # a password of its own per user
    dry = tmp_path / "dry"
    assert main(["lab-files", "--arena", "emulated-lab", "--robot", "emu-0", "--robot", "emu-1", "--emulated-camera",
                 "--connect", "tls/127.0.0.1:7447", "--out", str(dry)]) == 0
    assert json.loads(load_config(dry / "router.json5").get_json("access_control")) == normalized_acl(
        bus_acl([RobotNodeUser("lab", ("emulated-lab/emu-0", "emulated-lab/emu-1"), camera=True)]))
    for argv, why in ((["--world", "1", "--connect", "tcp/127.0.0.1:7447"], "tls/ (or quic/) endpoints"),
                      (["--world", "0", "--connect", "tls/127.0.0.1:7447"], "--world must be at least 1"),
                      (["--arena", "lab", "--robot", "a/b", "--connect", "tls/h:1"], "robot id 'a/b'"),
                      (["--arena", "lab", "--robot", "r", "--connect", "tls/h:1", "--out", str(tmp_path / "f" / "x")],
                       "Not a directory")):
        (tmp_path / "f").write_text("")
        capsys.readouterr()
        assert main(["lab-files", "--out", str(tmp_path / "o"), *argv]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and why in err and err.count("\n") == 1, err
