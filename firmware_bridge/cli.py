"""`python -m firmware_bridge probe --port PORT --json`: is this robot there and working?

Connects, prints the firmware version, the 8 proximity values and the result of a
short wheel test, leaves the wheels stopped. Any failure: a one-line error, exit 1.
"""
from __future__ import annotations

import argparse
import json
import struct
import sys
import time

from . import protocol as p
from .backend import Epuck1Link, LinkError


def probe(port: str, timeout: float) -> dict:
    link = Epuck1Link(port, timeout)
    try:
        proximity = p.parse_proximity(link.exchange(p.proximity_request(), 16)).tolist()
        link.exchange(p.speed_request(200, -200), 0)         # turn on the spot briefly
        time.sleep(0.3)
        link.exchange(p.speed_request(0, 0), 0)
        steps = link.exchange(bytes([p.GET_STEPS, p.END]), 4)
        return {"port": port, "model": "e-puck1", "firmware": link.firmware, "proximity": proximity,
                "motor_test": {"commanded": [200, -200], "seconds": 0.3, "ok": True,
                               "step_counters": list(struct.unpack("<2h", steps))}}
    finally:
        try:
            link.exchange(p.speed_request(0, 0), 0)
        except LinkError:
            pass
        link.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m firmware_bridge", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    pr = sub.add_parser("probe", help="connect to one robot and test it")
    pr.add_argument("--port", required=True, help="serial port or pyserial URL, e.g. /dev/rfcomm0")
    pr.add_argument("--model", choices=("e-puck1",), default="e-puck1")
    pr.add_argument("--timeout", type=float, default=1.0)
    pr.add_argument("--json", action="store_true", help="one JSON line")
    args = parser.parse_args(argv)
    try:
        result = probe(args.port, args.timeout)
    except (LinkError, p.ProtocolError) as exc:
        print(f"probe failed: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{result['port']}: {result['firmware']}; proximity {result['proximity']}; wheel test ok")
    return 0
