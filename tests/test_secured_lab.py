"""The secured lab as it runs: `run pair --bus` and the emulated lab's dry run over a TLS + password +
access-control router, every node logged in as its own user and publishing as it really does
(declared publishers, lockstep step services, control queries, liveliness tokens).

The router is ``python -m controller.bus.security router`` in its own process with the files that
``python -m controller.bus.security lab-files`` writes (router.json5, credentials.txt, one client config
per user) and test certificates made with openssl; only loopback, multicast scouting off.
"""
import json
import time
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")

from chains.cli import main  # noqa: E402
from chains.lab_pairs import lab_stack  # noqa: E402
from chains.pair import run_pairs  # noqa: E402
from chains.pair import PairConfig  # noqa: E402
from controller.bus.session import publisher  # noqa: E402
from controller.bus.security import (  # noqa: E402
    OPERATIONS, RobotNodeUser, bus_acl, load_config, router_config, write_lab_files)
from tests.test_bus_security import OPENSSL, free_port, make_ca, make_cert, router_process  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
LAB = REPO / "hw_configs" / "emulated_lab" / "lab.toml"
CLOCK_SCALE = 2.0
# one router for both: the simulated world of `run pair --bus --runs 2` and the emulated lab
ROBOT_NODES = [RobotNodeUser("world", ("a0/r0", "a0/r1", "a1/r0", "a1/r1"), true_poses=True),
               RobotNodeUser("lab", ("emulated-lab/emu-0", "emulated-lab/emu-1"), camera=True)]


@pytest.fixture(scope="module")
def secured(tmp_path_factory):
    if OPENSSL is None:
        pytest.skip("the openssl CLI is not installed: it makes the test certificates")
    d = tmp_path_factory.mktemp("secured")
    (d / "certs").mkdir()
    make_ca(d / "certs", "ca")
    make_cert(d / "certs", "router", "ca", "localhost", "subjectAltName=DNS:localhost,IP:127.0.0.1")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    write_lab_files(d, bus_acl(ROBOT_NODES), connect=[endpoint], listen=[endpoint])
    with router_process(d / "router.json5"):
        yield {"dir": d, "clients": d / "clients", "endpoint": endpoint}


def test_the_written_lab_files_are_secrets_and_load(secured):
    clients = secured["clients"]
    users = sorted(p.stem for p in clients.iterdir())
    assert users == sorted(["experiment", "controller", "observer", "tracker", "camera", "world", "lab"])
    for path in [secured["dir"] / "credentials.txt", *clients.iterdir()]:
        assert path.stat().st_mode & 0o077 == 0, path                  # readable by the owner only
    config = load_config(clients / "lab.json5")
    assert json.loads(config.get_json("transport/auth/usrpwd/user")) == "lab"
    assert json.loads(config.get_json("transport/link/tls/root_ca_certificate")) == str(secured["dir"] / "certs" / "ca.crt")


def test_run_pair_over_the_secured_router_gives_the_in_process_numbers(secured, tmp_path):
    args = ["run", "pair", "--runs", "2", "--t-learn", "1m", "--seed", "3", "--no-render", "--no-progress"]
    assert main(args + ["--out", str(tmp_path / "local")]) == 0
    assert main(args + ["--bus", "--zenoh-clients", str(secured["clients"]), "--out", str(tmp_path / "bus")]) == 0
    local, bus = (json.loads((tmp_path / d / "summary.json").read_text())["runs"] for d in ("local", "bus"))
    assert local == bus                                                # responses, weights: bit for bit
    assert any(x is not None for r in local for x in r["responses"])


@pytest.mark.realtime
def test_the_lab_dry_run_flows_over_the_secured_router(secured):
    """Homing on tracked poses, the held controllers' release, status and events over control, IR at the
    documented 10 Hz of lab time, a learner's brain read back by brain get."""
    ir = []
    with lab_stack(LAB, clock_scale=CLOCK_SCALE, clients=secured["clients"]) as stack:
        sub = stack.session.declare_subscriber("epuck/emulated-lab/*/ir", lambda s: ir.append(time.monotonic()))
        try:
            runs, finals = run_pairs([0], ["R"], PairConfig(t_learn_s=15.0), rig=stack.rig(log=lambda _: None))
            state = finals.state
            statuses = [stack.control(p, {"op": "status"}) for p in stack.prefixes]
        finally:
            sub.undeclare()
    assert state is not None and 135 <= state.ticks[0] <= 165          # 15 s of lab time at 0.1 s per tick
    for s in statuses:
        assert s["state"] == "held" and 135 <= s["ticks"] <= 165 and s["dropped"] == 0, s
    rate = len(ir) / (ir[-1] - ir[0]) / len(statuses)                  # per robot, wall clock
    assert 0.8 * 10 * CLOCK_SCALE <= rate <= 1.2 * 10 * CLOCK_SCALE, rate
    assert runs[0].outcomes or runs[0].responses                       # the observer judged tracked poses


def test_without_the_discovery_rule_a_declared_publisher_sends_nothing(secured):
    """Control: the generated ACL less its egress declare_subscriber rules is the shape of the old one, and
    the robot node's IR never reaches the controller (0 IR/s); with the rule the same declared publisher's
    samples arrive."""
    d = secured["dir"]
    acl = bus_acl(ROBOT_NODES)
    assert OPERATIONS["discover"] == (("egress", ("declare_subscriber",)),)
    blind = {**acl, "rules": [r for r in acl["rules"] if not r["id"].endswith("_discover_egress")]}
    blind["policies"] = [{**p, "rules": [r for r in p["rules"] if not r.endswith("_discover_egress")]}
                         for p in acl["policies"]]
    counts = {}
    for name, rules in (("generated", acl), ("without discovery", blind)):
        endpoint = f"tls/127.0.0.1:{free_port()}"
        with zenoh.open(router_config([endpoint], d / "certs" / "router.crt", d / "certs" / "router.key",
                                      d / "credentials.txt", rules)):
            clients = {}
            for user in ("lab", "controller"):
                config = load_config(secured["clients"] / f"{user}.json5")
                config.insert_json5("connect/endpoints", json.dumps([endpoint]))
                clients[user] = zenoh.open(config)
            try:
                got = []
                sub = clients["controller"].declare_subscriber("epuck/emulated-lab/emu-0/ir", lambda s: got.append(s.payload.to_bytes()))
                pub = publisher(clients["lab"], "epuck/emulated-lab/emu-0/ir")
                time.sleep(0.3)                                        # the subscriber's declaration travels
                for _ in range(10):
                    pub.put(b"ir")
                    time.sleep(0.05)
                time.sleep(0.2)
                counts[name] = len(got)
                pub.undeclare()
                sub.undeclare()
            finally:
                for session in clients.values():
                    session.close()
    assert counts == {"generated": 10, "without discovery": 0}, counts
