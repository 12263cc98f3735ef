"""One queue for everything a node receives, read by the node's own loop.

Zenoh calls subscriber, queryable and liveliness callbacks on its own threads. Here a callback
only copies what arrived and queues it, so a node's state is touched by one thread, in arrival
order, and a new neural state is applied between two ticks, never during one.
"""
from __future__ import annotations

import queue
import sys
import traceback

import zenoh

from .session import reply_exception


class Inbox:
    """``get()`` returns ``(tag, key, item)``: item is the payload bytes (subscriptions), the query
    (queryables; reply, then let it go) or True/False (a liveliness token appeared/vanished)."""

    def __init__(self, session: zenoh.Session):
        self.session = session
        self._queue: queue.Queue = queue.Queue()
        self._handles = []

    def subscribe(self, key: str, tag: str) -> None:
        put = self._queue.put
        self._handles.append(self.session.declare_subscriber(
            key, lambda s: put((tag, str(s.key_expr), s.payload.to_bytes()))))

    def serve(self, key: str, tag: str) -> None:
        put = self._queue.put
        self._handles.append(self.session.declare_queryable(key, lambda q: put((tag, str(q.key_expr), q))))

    def watch(self, key: str, tag: str) -> None:
        put = self._queue.put
        self._handles.append(self.session.liveliness().declare_subscriber(
            key, lambda s: put((tag, str(s.key_expr), s.kind == zenoh.SampleKind.PUT)), history=True))

    def get(self, timeout: float | None = None):
        try:
            return self._queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def close(self) -> None:
        for handle in self._handles:
            handle.undeclare()
        self._handles.clear()


def guarded(handle, tag: str, key: str, item) -> None:
    """Handle one inbox item; a failure is reported (and a query answered with it), never fatal to the node."""
    try:
        handle(tag, key, item)
    except Exception as exc:                      # noqa: BLE001 - one bad message must not take the node down
        print(f"{key}: {tag} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        traceback.print_exc(file=sys.stderr)
        if isinstance(item, zenoh.Query):
            try:
                reply_exception(item, exc)
            except Exception:                     # noqa: BLE001 - already answered or gone
                pass


def drained(owner, name: str, clear: bool) -> list:
    """``owner.<name>`` (a log), emptied if ``clear``: what a node hands out when asked for its log."""
    items = getattr(owner, name)
    if clear:
        setattr(owner, name, [])
    return items
