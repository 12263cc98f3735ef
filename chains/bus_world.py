"""`--bus`: the experiment's simulated world runs as a separate process, served over Zenoh on loopback.

The world node (a spawned process) builds the same simulator the in-process path builds and
serves it as a robot node (controller.remote); the experiment drives it through BusBackend,
so the numbers are the same as in-process. The node process is stopped at the end, also on
Ctrl-C or failure.
"""
from __future__ import annotations

import multiprocessing
import socket
from contextlib import contextmanager


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _world_node(endpoint, seeds, config, ready, stop):
    import zenoh

    from controller.bus import session_config
    from controller.remote import RobotNode

    from .pair import make_world

    with zenoh.open(session_config(listen=[endpoint])) as session:
        node = RobotNode(session, make_world(seeds, config), "world")
        ready.set()
        stop.wait()
        node.close()


@contextmanager
def bus_world(seeds, config, timeout: float = 30.0):
    """Yield a BusBackend to a world node process serving the runs' simulated world."""
    import zenoh

    from controller.bus import session_config
    from controller.remote import BusBackend

    ctx = multiprocessing.get_context("spawn")        # never fork after zenoh.open
    ready, stop = ctx.Event(), ctx.Event()
    endpoint = _free_endpoint()
    process = ctx.Process(target=_world_node, args=(endpoint, list(seeds), config, ready, stop),
                          name="world-node", daemon=True)
    process.start()
    try:
        if not ready.wait(timeout):
            raise RuntimeError(f"the world node did not start within {timeout} s")
        with zenoh.open(session_config(connect=[endpoint])) as session:
            backend = BusBackend(session, "world", timeout=timeout)
            try:
                yield backend
            finally:
                backend.close()
    finally:
        stop.set()
        process.join(timeout=10)
        if process.is_alive():
            process.terminate()
            process.join(timeout=5)
