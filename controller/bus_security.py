"""A secured Zenoh bus for a shared lab network: TLS, user/password, access control.

Every lab node is a Zenoh *client* of one router; the router enforces
(docs/bus-security.md):

- TLS on every link (the router proves itself with a certificate from the
  lab's CA; ``verify_name_on_connect`` stays on);
- user/password authentication (``transport/auth/usrpwd``): the router holds
  a dictionary of ``user:password`` lines, each node its own user;
- access control (``access_control``, default deny) by user name: only the
  experiment user may query ``epuck/<arena>/*/brain`` (Zenoh ACL cannot tell a
  query with payload, a *set*, from one without, a *get*, so both are reserved
  to it), only the controller may serve that queryable, and each robot node may
  publish only its own ``epuck/<arena>/<robot>/ir``.

Run the router: ``python -m controller.bus_security router --config hw_configs/zenoh/router.json5``.
Write a router config for another lab:
``python -m controller.bus_security config --arena lab --robot epuck-3 --robot epuck-7 --out router.json5``.
"""
from __future__ import annotations

import argparse
import json
import re
import signal
import sys
import threading
from pathlib import Path

import zenoh

from .bus import session_config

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


def _rule(rule_id, messages, flow, keys):
    return {"id": rule_id, "messages": list(messages), "flows": [flow], "permission": "allow", "key_exprs": list(keys)}


def lab_acl(arena: str, robots, experiment_user: str = "experiment", controller_user: str = "controller",
            observer_user: str = "observer") -> dict:
    """The ``access_control`` section for one arena: default deny, one user per robot node.

    Rule flows are seen from the router: *ingress* = a message the client sends,
    *egress* = a message the router forwards to the client. Data reach a
    subscriber only if the publisher may ``put`` (ingress) and the subscriber may
    receive it (egress ``put``) and declare its subscriber (ingress).
    """
    arena = _name("arena", arena)
    robots = [_name("robot id", r) for r in robots]
    users = [_name("user", u) for u in (experiment_user, controller_user, observer_user, *robots)]
    if len(set(users)) != len(users):
        raise SecurityConfigError(f"user names must be distinct: {users}")
    if not robots:
        raise SecurityConfigError("a lab needs at least one robot")
    k = f"epuck/{arena}/*"
    rules = [
        # experiment: the only user that may query the brains (get and set), and it may watch everything
        _rule("brain_query", ["query"], "ingress", [f"{k}/brain"]),
        _rule("brain_reply_out", ["reply"], "egress", [f"{k}/brain"]),
        _rule("watch_all", ["declare_subscriber"], "ingress", [f"epuck/{arena}/**"]),
        _rule("receive_all", ["put", "delete"], "egress", [f"epuck/{arena}/**"]),
        # controller: serves the brains, reads ir and da, drives wheels, reports events
        _rule("brain_serve", ["declare_queryable"], "ingress", [f"{k}/brain"]),
        _rule("brain_query_in", ["query"], "egress", [f"{k}/brain"]),
        _rule("brain_reply_in", ["reply"], "ingress", [f"{k}/brain"]),
        _rule("controller_subscribe", ["declare_subscriber"], "ingress", [f"{k}/ir", f"{k}/da"]),
        _rule("controller_receive", ["put"], "egress", [f"{k}/ir", f"{k}/da"]),
        _rule("controller_publish", ["put"], "ingress", [f"{k}/wheels", f"{k}/event"]),
        # observer: reads poses (world or tracker), publishes poses and dopamine
        _rule("observer_subscribe", ["declare_subscriber"], "ingress", [f"{k}/pose"]),
        _rule("observer_receive", ["put"], "egress", [f"{k}/pose"]),
        _rule("observer_publish", ["put"], "ingress", [f"{k}/pose", f"{k}/da"]),
    ]
    subjects = [{"id": u, "usernames": [u]} for u in (experiment_user, controller_user, observer_user)]
    policies = [
        {"id": "experiment", "rules": ["brain_query", "brain_reply_out", "watch_all", "receive_all"],
         "subjects": [experiment_user]},
        {"id": "controller", "rules": ["brain_serve", "brain_query_in", "brain_reply_in", "controller_subscribe",
                                       "controller_receive", "controller_publish"], "subjects": [controller_user]},
        {"id": "observer", "rules": ["observer_subscribe", "observer_receive", "observer_publish"],
         "subjects": [observer_user]},
    ]
    for robot in robots:           # a robot node publishes its own IR and listens to its own wheels, nothing else
        own = f"epuck/{arena}/{robot}"
        rules += [_rule(f"{robot}_publish", ["put"], "ingress", [f"{own}/ir"]),
                  _rule(f"{robot}_subscribe", ["declare_subscriber"], "ingress", [f"{own}/wheels"]),
                  _rule(f"{robot}_receive", ["put"], "egress", [f"{own}/wheels"])]
        subjects.append({"id": robot, "usernames": [robot]})
        policies.append({"id": robot, "rules": [f"{robot}_publish", f"{robot}_subscribe", f"{robot}_receive"],
                         "subjects": [robot]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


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


def write_router_config(path, arena: str, robots, experiment_user: str = "experiment", listen=("tls/[::]:7447",),
                        certificate="certs/router.crt", private_key="certs/router.key",
                        dictionary_file="credentials.txt") -> Path:
    """Write a router config (JSON, which is JSON5) for a lab; relative paths are relative to the written file."""
    config = {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {"tls": {"listen_certificate": str(certificate), "listen_private_key": str(private_key)}},
                      "auth": {"usrpwd": {"dictionary_file": str(dictionary_file)}}},
        "access_control": lab_acl(arena, robots, experiment_user),
    }
    path = Path(path)
    path.write_text(json.dumps(config, indent=2) + "\n")
    return path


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
    parser = argparse.ArgumentParser(prog="python -m controller.bus_security", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    router = sub.add_parser("router", help="run the lab's secured Zenoh router")
    router.add_argument("--config", required=True, help="router JSON5 file (hw_configs/zenoh/router.json5)")
    router.add_argument("--listen", action="append", help="override listen/endpoints, e.g. tls/192.0.2.10:7447")
    write = sub.add_parser("config", help="write a router config with the lab's access control")
    write.add_argument("--arena", required=True)
    write.add_argument("--robot", action="append", required=True, help="robot id (repeat)")
    write.add_argument("--experiment-user", default="experiment")
    write.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    try:
        if args.command == "config":
            print(write_router_config(args.out, args.arena, args.robot, args.experiment_user))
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
