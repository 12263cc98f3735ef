"""`python -m chains bench --bus`: the control loop's latency over the bus (a benchmark, not a test).

Three processes on loopback, as in a lab: a hub session (this process; the role of the lab's
router), a controller node (chains.nodes.controller_main, wall-clock mode) and a robot process
that publishes IR messages and waits for the wheel command each one causes. The time is taken
in the robot process from the IR put to the WHEELS message's arrival: IR -> hub -> controller
(one brain tick and the action module) -> hub -> robot.
"""
from __future__ import annotations

import multiprocessing
import os
import statistics
import time

GOALS_MS = {"bus_loop_median_ms": 2.0, "bus_loop_p99_ms": 10.0}
ROBOT = "bench/r0"


def _robot(endpoint, samples, period_s, results):
    import queue

    import zenoh

    from controller.bus import messages as m
    from controller.bus.session import publisher, session_config
    from controller.bus.topics import alive_key, robot_prefix, topic

    prefix = robot_prefix(ROBOT)
    arrived = queue.Queue()
    with zenoh.open(session_config(mode="client", connect=[endpoint])) as session:
        sub = session.declare_subscriber(topic(prefix, "wheels"),
                                         lambda s: arrived.put((time.perf_counter(), s.payload.to_bytes())))
        token = session.liveliness().declare_token(alive_key("robot", ROBOT))
        ir = publisher(session, topic(prefix, "ir"))
        readings = [67, 80, 300, 68, 67, 70, 1200, 67]
        latencies, lost = [], 0
        for seq in range(1, samples + 1):
            t0 = time.perf_counter()
            ir.put(m.encode(m.IR, seq, t0, readings))
            while True:
                try:
                    t1, data = arrived.get(timeout=1.0)
                except queue.Empty:
                    lost += 1
                    break
                if m.decode(data, expect=m.WHEELS).seq == seq:
                    latencies.append((t1 - t0) * 1e3)
                    break
            time.sleep(max(0.0, period_s - (time.perf_counter() - t0)))
        token.undeclare()
        sub.undeclare()
    results.put((latencies, lost))


def measure(samples: int = 2000, period_s: float = 0.005, warmup: int = 100) -> dict:
    import zenoh

    from controller.bus.session import session_config

    from .bus_stack import free_endpoint
    from .nodes import controller_main

    ctx = multiprocessing.get_context("spawn")
    endpoint = free_endpoint()
    with zenoh.open(session_config(mode="peer", listen=[endpoint])):
        controller = ctx.Process(target=controller_main, args=([endpoint], ROBOT),
                                 kwargs={"lockstep": False, "stale_s": 5.0, "parent": os.getpid()}, daemon=True)
        controller.start()
        results = ctx.Queue()
        time.sleep(3.0)                      # the controller imports numpy/numba and declares its keys
        robot = ctx.Process(target=_robot, args=(endpoint, samples + warmup, period_s, results), daemon=True)
        robot.start()
        try:
            latencies, lost = results.get(timeout=120 + samples * period_s * 4)
        finally:
            robot.join(timeout=10)
            controller.terminate()
            controller.join(timeout=10)
    latencies = sorted(latencies[warmup:])
    out = {
        "bus_loop_median_ms": statistics.median(latencies),
        "bus_loop_p99_ms": latencies[min(len(latencies) - 1, round(0.99 * len(latencies)))],
        "bus_loop_max_ms": latencies[-1], "samples": len(latencies), "lost": lost,
        "period_s": period_s, "cpus": os.cpu_count(),
    }
    out["goals_met"] = {k: out[k] < v for k, v in GOALS_MS.items()}
    return out
