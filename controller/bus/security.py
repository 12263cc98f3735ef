"""A secured Zenoh bus for a shared lab network: TLS, user/password, access control.

Every lab node is a Zenoh *client* of one router; the router enforces
(docs/bus-security.md):

- TLS on every link (the router proves itself with a certificate from the
  lab's CA; ``verify_name_on_connect`` stays on);
- user/password authentication (``transport/auth/usrpwd``): the router holds
  a dictionary of ``user:password`` lines, each node its own user;
- access control (``access_control``, default deny) by user name, generated from
  what each node does on the bus (bus_acl): only the experiment user may query
  ``epuck/<arena>/*/brain`` (Zenoh ACL cannot tell a query with payload, a *set*,
  from one without, a *get*, so both are reserved to it), only the controller
  may serve it, and a robot node may publish only the ``ir`` of the robots it serves.

Run the router: ``python -m controller.bus.security router --config hw_configs/zenoh/router.json5``.
Write a lab's router config, credentials and one client config per user:
``python -m controller.bus.security lab-files --arena lab --robot epuck-3 --robot epuck-7
--connect tls/192.0.2.10:7447 --out DIR``.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import secrets
import signal
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import zenoh

from .session import session_config

TLS = "transport/link/tls"
USRPWD = "transport/auth/usrpwd"
# config keys holding file paths; relative ones are resolved against the config file's directory
PATH_KEYS = (f"{TLS}/root_ca_certificate", f"{TLS}/listen_certificate", f"{TLS}/listen_private_key",
             f"{TLS}/connect_certificate", f"{TLS}/connect_private_key", f"{USRPWD}/dictionary_file")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")   # a key chunk and a dictionary user: no / * $ # : or spaces


class SecurityConfigError(ValueError):
    """A security setting that cannot work (bad name, missing file)."""


def _name(kind: str, value: str) -> str:
    if not isinstance(value, str) or not _NAME.match(value):
        raise SecurityConfigError(f"{kind} {value!r}: use letters, digits, '-', '_' or '.' only")
    return value


# What each thing a node does asks of the router's access control, seen from the router: *ingress*
# = a message the client sends in, *egress* = a message the router sends out to it (zenoh's ACL message
# kinds: put, delete, declare_subscriber, query, reply, declare_queryable, liveliness_token,
# declare_liveliness_subscriber, liveliness_query). Each entry was measured with zenoh 1.10 by taking
# it out of a running bus (docs/bus-security.md): a declared publisher sends only while it knows of a
# matching subscriber, so it must be told of them (egress declare_subscriber: without it no IR and no
# WHEELS flow at all); a liveliness subscriber, history included, needs only the tokens themselves.
OPERATIONS = {
    "publish": (("ingress", ("put",)),),
    "subscribe": (("ingress", ("declare_subscriber",)), ("egress", ("put",))),
    "serve": (("ingress", ("declare_queryable", "reply")), ("egress", ("query",))),
    "query": (("ingress", ("query",)), ("egress", ("reply",))),
    "token": (("ingress", ("liveliness_token",)),),
    "watch": (("ingress", ("declare_liveliness_subscriber",)), ("egress", ("liveliness_token",))),
    # who subscribes to what: tells a publisher where its samples may go, grants no data
    "discover": (("egress", ("declare_subscriber",)),),
}


def _rule(rule_id, messages, flow, keys):
    return {"id": rule_id, "messages": list(messages), "flows": [flow], "permission": "allow", "key_exprs": list(keys)}


@dataclass(frozen=True)
class RobotNodeUser:
    """A robot node's user; its node name is the same (``epuck/node/<name>/...``).

    ``robots``: the ``arena/robot`` ids it serves: it may publish only their ``ir`` (and, with
    ``true_poses``, a simulated world, their ``pose``) and hear only their ``wheels``. ``camera``:
    it also publishes its arenas' detection frames (the emulated lab's simulated overhead camera).
    """
    name: str
    robots: tuple
    true_poses: bool = False
    camera: bool = False


def bus_acl(robot_nodes, experiment_user: str = "experiment", controller_user: str = "controller",
            observer_user: str = "observer", tracker_user: str = "tracker", camera_user: str = "camera",
            observer_node: str = "observer") -> dict:
    """The ``access_control`` section for the robots of ``robot_nodes`` (RobotNodeUser, ...): default deny.

    Each user may do what its node does on the bus, on its own keys, and nothing else:

    - experiment: query the node services, every robot's ``control`` and ``brain`` (get and set:
      Zenoh ACL cannot tell a query with payload from one without), watch everything in its arenas,
      drive the wheels while homing, watch who is alive;
    - controller: serve ``brain`` and ``control``, hear ``ir`` and ``da``, publish ``wheels``,
      ``event`` and ``status``, watch its robot's token;
    - observer: hear poses, publish ``da``, serve its control; tracker: hear detection frames,
      publish ``pose`` and ``tracking``; camera: publish detection frames;
    - a robot node: serve its node services, publish its robots' ``ir``, hear their ``wheels``.
    """
    nodes = [RobotNodeUser(_name("robot node", n.name), tuple(n.robots), n.true_poses, n.camera) for n in robot_nodes]
    if not nodes or not all(n.robots for n in nodes):
        raise SecurityConfigError("a lab needs at least one robot node serving at least one robot")
    robots = [r for n in nodes for r in n.robots]
    for robot in robots:
        parts = robot.split("/") if isinstance(robot, str) else [None]
        if len(parts) != 2:
            raise SecurityConfigError(f"robot {robot!r}: give robots as arena/robot, e.g. lab/epuck-3")
        for part in parts:
            _name("arena or robot id", part)
    if len(set(robots)) != len(robots):
        raise SecurityConfigError(f"a robot is served by two robot nodes: {robots}")
    users = [_name("user", u) for u in (experiment_user, controller_user, observer_user, tracker_user,
                                         camera_user, *(n.name for n in nodes))]
    if len(set(users)) != len(users):
        raise SecurityConfigError(f"user names must be distinct: {users}")
    arenas = sorted({r.split("/")[0] for r in robots})

    def per_arena(*tails):
        return [f"epuck/{a}/{t}" for a in arenas for t in tails]

    grants = {u: {} for u in users}                      # user -> {operation: keys}

    def grant(user, **ops):
        for op, keys in ops.items():
            grants[user].setdefault(op, []).extend(keys)

    grant(experiment_user, query=["epuck/node/**", *per_arena("*/control", "*/brain")], subscribe=per_arena("**"),
          publish=per_arena("*/wheels"), token=[f"epuck/alive/experiment/{experiment_user}"],
          watch=["epuck/alive/**"])
    grant(controller_user, serve=per_arena("*/brain", "*/control"), subscribe=per_arena("*/ir", "*/da"),
          publish=per_arena("*/wheels", "*/event", "*/status"),
          token=[f"epuck/alive/controller/{a}/*" for a in arenas], watch=[f"epuck/alive/robot/{a}/*" for a in arenas])
    grant(observer_user, subscribe=["epuck/*/*/pose"],        # what ObserverNode subscribes (any arena)
          publish=per_arena("*/da"), serve=[f"epuck/node/{_name('observer node', observer_node)}/control"],
          token=[f"epuck/alive/observer/{observer_node}"])
    grant(tracker_user, subscribe=per_arena("tracker/detections"), publish=per_arena("*/pose", "*/tracking"),
          token=[f"epuck/alive/tracker/{a}" for a in arenas])
    grant(camera_user, publish=per_arena("tracker/detections"))
    for n in nodes:
        own = [f"epuck/{r}" for r in n.robots]
        grant(n.name, serve=[f"epuck/node/{n.name}/*"], publish=[f"{p}/ir" for p in own],
              subscribe=[f"{p}/wheels" for p in own],
              token=[f"epuck/alive/robot/{r}" for r in n.robots] + [f"epuck/alive/world/{n.name}"])
        if n.true_poses:
            grant(n.name, publish=[f"{p}/pose" for p in own])
        if n.camera:
            grant(n.name, publish=sorted({f"epuck/{r.split('/')[0]}/tracker/detections" for r in n.robots}))
    rules, subjects, policies = [], [], []
    for user, ops in grants.items():
        ids = []
        for op, keys in [*ops.items(), ("discover", ["epuck/**"])]:
            for flow, messages in OPERATIONS[op]:
                ids.append(f"{user}_{op}_{flow}")
                rules.append(_rule(ids[-1], messages, flow, keys))
        subjects.append({"id": user, "usernames": [user]})
        policies.append({"id": user, "rules": ids, "subjects": [user]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def lab_acl(arena: str, robots, robot_node: str = "lab", camera: bool = False, **users) -> dict:
    """The ACL of a lab (hw_configs/<lab>/lab.toml): its robots served by one robot node, as
    ``python -m chains node robots`` serves them (``camera``: with the emulated lab's simulated
    camera); ``users`` as for bus_acl."""
    arena = _name("arena", arena)
    robots = [_name("robot id", r) for r in robots]
    if not robots:
        raise SecurityConfigError("a lab needs at least one robot")
    return bus_acl([RobotNodeUser(robot_node, tuple(f"{arena}/{r}" for r in robots), camera=camera)], **users)


def world_acl(n_arenas: int, robots_per_arena: int = 2, node: str = "world", **users) -> dict:
    """The ACL of a simulated world of arenas a0, a1, ... (``run pair|chain --bus``): its robot node
    publishes the robots' true poses."""
    robots = tuple(f"a{i}/r{j}" for i in range(n_arenas) for j in range(robots_per_arena))
    return bus_acl([RobotNodeUser(node, robots, true_poses=True)], **users)


def _insert(config: zenoh.Config, key: str, value) -> None:
    try:
        config.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise SecurityConfigError(f"zenoh config {key}: {exc}") from None


def _file(kind: str, path) -> str:
    p = Path(path)
    if not p.is_file():
        raise SecurityConfigError(f"{kind} {p}: no such file")
    return str(p.resolve())


def router_config(listen, certificate, private_key, dictionary_file, acl: dict | None,
                  client_ca=None) -> zenoh.Config:
    """A router listening on TLS endpoints, checking users against ``dictionary_file``, enforcing ``acl``.

    ``client_ca`` turns on mutual TLS: clients must then present a certificate signed by it.
    """
    if not listen or any(not str(e).startswith(("tls/", "quic/")) for e in listen):
        raise SecurityConfigError(f"a secured router listens on tls/ (or quic/) endpoints only, got {list(listen)}")
    c = session_config("router", listen=listen)
    _insert(c, "scouting/gossip/enabled", False)
    _insert(c, f"{TLS}/listen_certificate", _file("TLS certificate", certificate))
    _insert(c, f"{TLS}/listen_private_key", _file("TLS private key", private_key))
    _insert(c, f"{USRPWD}/dictionary_file", _file("credentials dictionary", dictionary_file))
    if client_ca is not None:
        _insert(c, f"{TLS}/root_ca_certificate", _file("client CA", client_ca))
        _insert(c, f"{TLS}/enable_mtls", True)
    if acl is not None:
        _insert(c, "access_control", acl)
    return c


def client_config(connect, user: str, password: str, root_ca, certificate=None, private_key=None) -> zenoh.Config:
    """A client of the secured router: trusts ``root_ca``, logs in as ``user``; optional client certificate (mTLS)."""
    if not password:
        raise SecurityConfigError(f"user {user!r}: empty password")
    c = session_config("client", connect=connect)
    _insert(c, f"{TLS}/root_ca_certificate", _file("root CA", root_ca))
    _insert(c, f"{USRPWD}/user", _name("user", user))
    _insert(c, f"{USRPWD}/password", password)
    if (certificate is None) != (private_key is None):
        raise SecurityConfigError("a client certificate needs its private key, and the other way round")
    if certificate is not None:
        _insert(c, f"{TLS}/connect_certificate", _file("client certificate", certificate))
        _insert(c, f"{TLS}/connect_private_key", _file("client private key", private_key))
        _insert(c, f"{TLS}/enable_mtls", True)        # the client sends its certificate only with this set
    return c


def load_config(path, listen=None) -> zenoh.Config:
    """A JSON5 config file, with its relative file paths taken relative to the file; ``listen`` overrides endpoints."""
    path = Path(path)
    try:
        c = zenoh.Config.from_file(str(path))
    except zenoh.ZError as exc:
        raise SecurityConfigError(f"{path}: {exc}") from None
    for key in PATH_KEYS:
        value = json.loads(c.get_json(key))
        if isinstance(value, str) and not Path(value).is_absolute():
            _insert(c, key, str((path.parent / value).resolve()))
    if listen:
        _insert(c, "listen/endpoints", list(listen))
    return c


def write_router_config(path, acl: dict, listen=("tls/[::]:7447",), certificate="certs/router.crt",
                        private_key="certs/router.key", dictionary_file="credentials.txt") -> Path:
    """Write a router config (JSON, which is JSON5) enforcing ``acl``; relative paths are relative to the file."""
    config = {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {"tls": {"listen_certificate": str(certificate), "listen_private_key": str(private_key)}},
                      "auth": {"usrpwd": {"dictionary_file": str(dictionary_file)}}},
        "access_control": acl,
    }
    path = Path(path)
    path.write_text(json.dumps(config, indent=2) + "\n")
    return path


def client_config_dict(connect, user: str, password: str, root_ca) -> dict:
    """A node's client config as a JSON5 document (what client_config builds, without client certificates)."""
    return {"mode": "client", "connect": {"endpoints": list(connect)}, "listen": {"endpoints": []},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}, "delay": 0},
            "transport": {"link": {"tls": {"root_ca_certificate": str(root_ca), "verify_name_on_connect": True}},
                          "auth": {"usrpwd": {"user": _name("user", user), "password": password}}}}


def _write_secret(path: Path, text: str) -> None:
    """Readable by its owner only (a password inside), written whole."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.chmod(path, 0o600)


def write_lab_files(folder, acl: dict, connect, listen=("tls/[::]:7447",)) -> dict:
    """A secured lab's files in ``folder``: ``router.json5`` enforcing ``acl``, ``credentials.txt`` with a
    fresh random password per user of the ACL, and ``clients/<user>.json5``, each user's client config
    (connecting to ``connect``, trusting ``certs/ca.crt``). Secrets are written mode 600. The
    certificates (``certs/ca.crt``, ``certs/router.crt``, ``certs/router.key``) are made separately
    (openssl, docs/bus-security.md). Returns {user: password}."""
    folder = Path(folder)
    users = [u for subject in acl["subjects"] for u in subject["usernames"]]
    if not connect or any(not str(e).startswith(("tls/", "quic/")) for e in connect):
        raise SecurityConfigError(f"clients of a secured router connect to tls/ (or quic/) endpoints, got {list(connect)}")
    (folder / "clients").mkdir(parents=True, exist_ok=True)
    write_router_config(folder / "router.json5", acl, listen)
    passwords = {u: secrets.token_urlsafe(24) for u in users}
    _write_secret(folder / "credentials.txt", "".join(f"{u}:{p}\n" for u, p in passwords.items()))
    for user, password in passwords.items():
        _write_secret(folder / "clients" / f"{user}.json5",
                      json.dumps(client_config_dict(connect, user, password, "../certs/ca.crt"), indent=2) + "\n")
    return passwords


def run_router(config: zenoh.Config, stop: threading.Event | None = None) -> None:
    """Open the router session and keep it until ``stop`` is set (or SIGINT / SIGTERM)."""
    stop = stop or threading.Event()
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        raise SecurityConfigError(f"the router did not start: {exc}") from None
    with session:
        print(f"router {session.zid()} listening on {json.loads(config.get_json('listen/endpoints'))}", flush=True)
        while not stop.wait(0.2):
            pass


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m controller.bus.security", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    router = sub.add_parser("router", help="run the lab's secured Zenoh router")
    router.add_argument("--config", required=True, help="router JSON5 file (hw_configs/zenoh/router.json5)")
    router.add_argument("--listen", action="append", help="override listen/endpoints, e.g. tls/192.0.2.10:7447")
    write = sub.add_parser("config", help="write a router config with the lab's access control")
    write.add_argument("--arena", required=True)
    write.add_argument("--robot", action="append", required=True, help="robot id (repeat)")
    write.add_argument("--experiment-user", default="experiment")
    write.add_argument("--out", required=True)
    files = sub.add_parser("lab-files", help="write a secured lab's router config, credentials and one client "
                                             "config per user (certificates: see docs/bus-security.md)")
    what = files.add_mutually_exclusive_group(required=True)
    what.add_argument("--arena", help="the lab's name ([lab] name of its lab.toml); give its robots with --robot")
    what.add_argument("--world", type=int, metavar="N", help="a simulated world of N arenas (run pair|chain --bus)")
    files.add_argument("--robot", action="append", default=[], help="with --arena: robot id (repeat)")
    files.add_argument("--emulated-camera", action="store_true",
                       help="with --arena: the robot node also runs the simulated camera (an emulated lab's dry run)")
    files.add_argument("--connect", action="append", required=True, metavar="ENDPOINT",
                       help="the router's address as the nodes dial it, e.g. tls/192.0.2.10:7447")
    files.add_argument("--listen", action="append", metavar="ENDPOINT", help="router listen endpoint (default tls/[::]:7447)")
    files.add_argument("--out", required=True, metavar="DIR")
    args = parser.parse_args(argv)
    try:
        if args.command == "config":
            print(write_router_config(args.out, lab_acl(args.arena, args.robot, experiment_user=args.experiment_user)))
            return 0
        if args.command == "lab-files":
            if args.arena:
                acl = lab_acl(args.arena, args.robot, camera=args.emulated_camera)
            elif args.world < 1:
                raise SecurityConfigError(f"--world must be at least 1 arena, got {args.world}")
            else:
                acl = world_acl(args.world)
            users = write_lab_files(args.out, acl, args.connect, args.listen or ("tls/[::]:7447",))
            print(f"wrote {Path(args.out) / 'router.json5'}, credentials.txt and clients/<user>.json5 for "
                  f"{', '.join(users)}; put the certificates in {Path(args.out) / 'certs'}")
            return 0
        config = load_config(args.config, args.listen)
        for key in PATH_KEYS:
            value = json.loads(config.get_json(key))
            if value is not None and not Path(value).is_file():
                raise SecurityConfigError(f"{args.config}: {key} = {value}: no such file (docs/bus-security.md)")
        zenoh.init_log_from_env_or("warn")          # refused logins and TLS failures show up; RUST_LOG=debug for more
        stop = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        run_router(config, stop)
    except SecurityConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:                       # lab-files / config: the output cannot be written
        print(f"error: {exc.filename or getattr(args, 'out', None)}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
