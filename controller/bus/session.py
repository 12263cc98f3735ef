"""Zenoh sessions and the brain get/set service (virtual agent replacement).

Keys follow ``epuck/<arena>/<robot>/<topic>`` (docs/bus.md). The brain service
answers queries on ``epuck/<arena>/<robot>/brain``: a query without payload
gets the agent's neural state (a neural-state archive, docs/state-format.md);
a query whose payload is such an archive sets it. Queries are read from a
channel by the controller's own loop between ticks (never inside a Zenoh
callback), so a new state is applied only between Euler steps; it is fully
validated first, and a rejected state leaves the running brain untouched.

Every refusal on the bus is one format (docs/bus.md, "Queries and replies"): a Zenoh *error* reply (never an ok
reply) whose payload is UTF-8 JSON ``{"ok": false, "error": "<code>", "message": "<one line>"}`` with
encoding ``application/json``; the codes are ERROR_CODES.
"""
from __future__ import annotations

import json
import time

import zenoh

from ..backend import NotSupported
from .messages import MessageError, description
from ..state import StateError

ERROR_CODES = description()["replies"]["error"]["codes"]      # code -> meaning (controller/bus/messages.json)


class Refused(ValueError):
    """A request refused with one of ERROR_CODES."""

    def __init__(self, code: str, message: str):
        assert code in ERROR_CODES, code
        super().__init__(message)
        self.code = code


def error_code(exc: BaseException) -> str:
    if isinstance(exc, Refused):
        return exc.code
    if isinstance(exc, NotSupported):
        return "not_supported"
    if isinstance(exc, StateError):
        return "invalid_state"
    if isinstance(exc, MessageError):
        return "malformed_message"
    if isinstance(exc, (ValueError, TypeError, KeyError, IndexError)):
        return "invalid_request"
    return "internal"


def reply_error(query, code: str, message: str) -> None:
    """Answer ``query`` with the bus's one error format."""
    assert code in ERROR_CODES, code
    query.reply_err(json.dumps({"ok": False, "error": code, "message": message}),
                    encoding=zenoh.Encoding.APPLICATION_JSON)


def reply_exception(query, exc: BaseException) -> None:
    """Answer ``query`` with what ``exc`` says went wrong (error_code names the kind)."""
    code = error_code(exc)
    if code == "internal":
        message = f"{type(exc).__name__}: {exc}"
    elif isinstance(exc, KeyError):
        message = f"missing key {exc}"
    else:
        message = str(exc)
    reply_error(query, code, message)


def reply_json(query, key: str, reply: dict) -> None:
    query.reply(key, json.dumps(reply), encoding=zenoh.Encoding.APPLICATION_JSON)


def control_command(payload: bytes) -> dict:
    """A control query's payload: a UTF-8 JSON object with an ``op`` (empty: ``{}``); else Refused."""
    try:
        cmd = json.loads(payload or b"{}")
    except ValueError as exc:
        raise Refused("invalid_request", f"a control command is a UTF-8 JSON object: {exc}") from None
    if not isinstance(cmd, dict):
        raise Refused("invalid_request", f"a control command is a JSON object, not {type(cmd).__name__}")
    return cmd


def error_of(err) -> tuple[str, str]:
    """(code, message) of an error reply: ours, or ("zenoh", text) for one Zenoh made itself (e.g.
    "Timeout": a matching queryable did not answer within the query's timeout)."""
    text = err.payload.to_string()
    try:
        body = json.loads(text)
    except ValueError:
        body = None
    if isinstance(body, dict) and body.get("ok") is False and body.get("error") in ERROR_CODES:
        return body["error"], str(body.get("message", ""))
    return "zenoh", text


def session_config(mode: str = "peer", listen=(), connect=(), multicast: bool = False) -> zenoh.Config:
    """A Zenoh config with explicit endpoints; multicast scouting off unless asked for."""
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast)))
    c.insert_json5("scouting/delay", "0")
    c.insert_json5("listen/endpoints", json.dumps(list(listen)))
    c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return c


def publisher(session, key: str):
    """A publisher for lockstep traffic: sent at once, and never dropped under load (a lost IR or DA
    message would stall the lockstep clock until its timeout)."""
    return session.declare_publisher(key, express=True, congestion_control=zenoh.CongestionControl.BLOCK)


def brain_key(arena: str, robot: str) -> str:
    return f"epuck/{arena}/{robot}/brain"


def one_brain_key(key: str) -> str:
    """``key`` if it names one robot's brain (``epuck/<arena>/<robot>/brain``); else ValueError saying why.

    A wildcard is refused: a query reaches every matching controller, so a set would replace every
    matching brain at once and a get would keep whichever answered first."""
    try:
        zenoh.KeyExpr(key)
    except zenoh.ZError as exc:
        why = str(exc).split(" at /", 1)[0]                   # zenoh appends its own source path
        raise ValueError(f"{key!r} is not a valid key expression: {why}") from None
    if any(chunk in ("*", "**") or "$*" in chunk for chunk in key.split("/")):
        raise ValueError(f"{key!r} is a wildcard: name one robot's brain, e.g. epuck/lab/epuck-3/brain "
                         "(a query on a wildcard reaches every matching controller)")
    if not key.startswith("epuck/") or not key.endswith("/brain") or key.count("/") < 3:
        raise ValueError(f"{key!r} is not a brain key: epuck/<arena>/<robot>/brain, e.g. epuck/a0/r1/brain")
    return key


class BrainServiceError(RuntimeError):
    """A brain get/set that was refused, or got no answer; ``code`` is the reply's error code (ERROR_CODES,
    "zenoh" for an error Zenoh made itself, None when nothing answered)."""

    code: str | None = None


def answer_brain_query(query, key: str, brain, agent: int = 0) -> bool:
    """Answer one get/set query on a brain's key; True if a new state was applied."""
    payload = query_payload(query)
    if brain is None:
        reply_error(query, "no_neural_state", f"{key}: this robot runs a rule-based expert, which has no neural state")
        return False
    if not payload:
        query.reply(key, brain.to_bytes(agents=[agent]), encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM)
        return False
    try:
        brain.replace_agent_from_bytes(agent, payload, source=f"brain set on {key}")
    except StateError as exc:
        reply_exception(query, exc)
        return False
    reply_json(query, key, {"ok": True, "ticks": int(brain.state.ticks[agent])})
    return True


def query_payload(query) -> bytes:
    return query.payload.to_bytes() if query.payload is not None else b""


class BrainService:
    """Serves one agent of a Brain on ``key``; call ``serve_pending()`` between ticks."""

    def __init__(self, session: zenoh.Session, key: str, brain, agent: int = 0):
        self.key, self.brain, self.agent = key, brain, agent
        self._queries = session.declare_queryable(key)
        self.replaced = 0

    def serve_pending(self) -> int:
        served = 0
        while (query := self._queries.try_recv()) is not None:
            with query:
                self.replaced += answer_brain_query(query, self.key, self.brain, self.agent)
            served += 1
        return served

    def close(self) -> None:
        self._queries.undeclare()


def first_reply(session, key: str, payload, timeout: float, retry: bool = True):
    """The first reply to a query on ``key``, asking again while no route exists yet (unless not
    ``retry``: a request that must not be repeated); None after ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:                       # no route yet (a node starting, a link coming up): ask again
        replies = list(session.get(key, payload=payload, timeout=max(0.01, deadline - time.monotonic())))
        if replies:
            return replies[0]
        if not retry or time.monotonic() >= deadline:
            return None
        time.sleep(0.02)


def request(session, key: str, payload, timeout: float, error=BrainServiceError, retry: bool = True) -> bytes:
    """The payload of the first reply on ``key``; ``error`` if none came or the reply is an error."""
    reply = first_reply(session, key, payload, timeout, retry)
    if reply is None:
        raise error(f"nothing answered on {key} within {timeout} s")
    if reply.ok is None:
        code, message = error_of(reply.err)
        exc = error(f"{key}: {message}")
        exc.code = code
        raise exc
    return reply.ok.payload.to_bytes()


def request_json(session, key: str, message: dict, timeout: float, error=BrainServiceError) -> dict:
    return json.loads(request(session, key, json.dumps(message).encode(), timeout, error))


def get_brain(session, key: str, timeout: float = 5.0) -> bytes:
    return request(session, key, None, timeout)


def set_brain(session, key: str, data: bytes, timeout: float = 5.0) -> dict:
    return json.loads(request(session, key, data, timeout))
