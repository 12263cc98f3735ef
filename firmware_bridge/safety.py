"""Stopping the robots when the process is told to stop (SIGINT, SIGTERM) or exits."""
from __future__ import annotations

import signal
from contextlib import contextmanager


@contextmanager
def stop_on_signals(backend, signals=(signal.SIGINT, signal.SIGTERM)):
    """Inside the block, SIGINT/SIGTERM first command zero wheel speed, then end the process as usual.

    (The e-puck firmware keeps its last speed forever: a controller killed mid-move would leave the
    robot driving.) SIGINT still raises KeyboardInterrupt (uncaught, Python then dies by SIGINT) and
    SIGTERM exits with status 128 + 15.
    """
    previous = {}

    def handler(signum, frame):
        try:
            backend.stop()
        finally:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            raise SystemExit(128 + signum)

    for sig in signals:
        previous[sig] = signal.signal(sig, handler)
    try:
        yield backend
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
