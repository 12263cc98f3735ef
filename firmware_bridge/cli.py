"""`python -m firmware_bridge probe|calibrate`: is this robot there and working; measure its IR baseline.

probe: connects, prints the firmware version, the 8 proximity values and the result of a short
wheel test (the step counters must move the commanded way), leaves the wheels stopped.
calibrate: with nothing in the robot's IR range, reads N proximity samples and writes the
per-sensor median into the robot's TOML file as [calibration] ir_baseline.
Any failure: one line on stderr saying what to check, exit code 1 (no traceback).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from . import protocol as p
from .calibrate import (PartnerNotSeen, baseline, measure, partner_curve, partner_threshold, sim_detection_gap,
                        write_calibration, write_ir_baseline)
from .config import ConfigError, load_robot
from .drivers import MODELS, PROTOCOLS, Driver
from .link import Backoff, Epuck1Link, LinkError

PROBE_SPEED, PROBE_SECONDS = 200, 0.3


class ProbeFailed(RuntimeError):
    pass


def _stop_and_close(driver: Driver, link: Epuck1Link) -> None:
    try:
        driver.stop()
    except LinkError:
        pass
    link.close()


def probe(port: str, timeout: float, model: str = "e-puck1", protocol: str = "binary",
          reconnect: Backoff | None = None) -> dict:
    # One reopening only: on Bluetooth, opening an absent robot's port blocks for the page timeout (~5 s).
    link = Epuck1Link(port, timeout, reconnect=reconnect or Backoff(attempts=1, base_s=0.5, max_s=0.5),
                      expected_model=model)
    driver = Driver(link, model, protocol)
    try:
        proximity = driver.proximity().tolist()
        before = driver.steps()
        driver.set_speed(PROBE_SPEED, -PROBE_SPEED)                 # turn on the spot briefly
        time.sleep(PROBE_SECONDS)
        driver.stop()
        after = driver.steps()
        moved = [p.steps_delta(b, a) for b, a in zip(before, after)]
        ok = moved[0] > 0 and moved[1] < 0
        return {"port": port, "model": model, "protocol": protocol, "firmware": link.firmware,
                "hw_version": link.hw_version, "proximity": proximity,
                "motor_test": {"commanded": [PROBE_SPEED, -PROBE_SPEED], "seconds": PROBE_SECONDS,
                               "steps_moved": moved, "ok": ok},
                "discarded_exchanges": dict(link.discards)}
    finally:
        _stop_and_close(driver, link)


def calibrate(config: str, port: str | None, samples: int, timeout: float, protocol: str) -> dict:
    robot = load_robot(config)
    port = port or robot.port
    if port == "emulated":
        raise ConfigError(f"{robot.path}: transport.port: is 'emulated'; pass --port")
    if robot.transport != "serial":
        raise ConfigError(f"{robot.path}: transport.kind: calibrate needs a serial robot, got {robot.transport!r}")
    link = Epuck1Link(port, timeout, expected_model=robot.model)
    driver = Driver(link, robot.model, protocol)
    try:
        driver.stop()
        values = baseline(measure(driver, samples))
    finally:
        _stop_and_close(driver, link)
    write_ir_baseline(robot.path, values)
    return {"config": str(robot.path), "robot": robot.id, "port": port, "samples": samples, "ir_baseline": values}


def ask_to_place(gap) -> None:
    """The operator moves the partner robot; Enter when it is there."""
    if gap is None:
        input("Take the partner robot away (nothing within 10 cm), then press Enter ")
    else:
        input(f"Put the partner robot facing this one's front, {gap * 1000:.0f} mm between the shells, "
              f"then press Enter ")


def calibrate_partner(config: str, port: str | None, samples: int, timeout: float, protocol: str,
                      place=ask_to_place) -> dict:
    """The robot-to-robot IR curve and the partner threshold, written to the robot's file (docs/lab.md)."""
    robot = load_robot(config)
    port = port or robot.port
    if port == "emulated":
        raise ConfigError(f"{robot.path}: transport.port: is 'emulated'; pass --port")
    link = Epuck1Link(port, timeout, expected_model=robot.model)
    driver = Driver(link, robot.model, protocol)
    try:
        driver.stop()
        curve, alone = partner_curve(driver, place, samples, baseline=robot.ir_baseline)
    finally:
        _stop_and_close(driver, link)
    gap = sim_detection_gap()
    threshold = partner_threshold(curve, alone, gap)
    write_calibration(robot.path, {"ir_partner_curve": curve} | ({} if threshold is None else
                                                                  {"ir_partner_threshold": threshold}))
    result = {"config": str(robot.path), "robot": robot.id, "port": port, "sim_detection_gap_m": gap,
              "no_partner": {"median": alone[0], "sd": round(alone[1], 2)}, "ir_partner_curve": curve,
              "ir_partner_threshold": threshold}
    if threshold is None:
        print(json.dumps(result))
        raise PartnerNotSeen(f"{robot.path}: at the simulator's detection gap ({gap * 1000:.0f} mm) the partner reads "
                             f"{float(np.interp(gap, *np.array(curve).T)):.0f} counts, within the noise of "
                             f"{alone[0]:.0f} ± {alone[1]:.1f} with no partner: the curve is written, no threshold; "
                             f"use [perception] source = \"tof\" or \"tracker\", or reflective skirts (docs/lab.md)")
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m firmware_bridge", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    pr = sub.add_parser("probe", help="connect to one robot and test it")
    pr.add_argument("--port", required=True, help="serial port or pyserial URL, e.g. /dev/rfcomm0")
    pr.add_argument("--model", choices=MODELS, default="e-puck1")
    pr.add_argument("--protocol", choices=PROTOCOLS, default="binary")
    pr.add_argument("--timeout", type=float, default=1.0, help="seconds per reply (default 1)")
    pr.add_argument("--json", action="store_true", help="one JSON line")
    ca = sub.add_parser("calibrate", help="measure the IR baseline (nothing in range!) into the robot's TOML")
    ca.add_argument("--config", required=True, help="the robot's file, hw_configs/<lab>/robots/<robot>.toml")
    ca.add_argument("--port", help="overrides the file's transport.port")
    ca.add_argument("--samples", type=int, default=20, help="proximity readings, median per sensor (default 20)")
    ca.add_argument("--protocol", choices=PROTOCOLS, default="binary")
    ca.add_argument("--timeout", type=float, default=1.0)
    ca.add_argument("--partner", action="store_true",
                    help="record the robot-to-robot IR curve with a second robot at known gaps (prompts for each)")
    args = parser.parse_args(argv)
    try:
        if args.command == "calibrate":
            if args.samples < 1:
                raise ConfigError("--samples must be at least 1")
            run = calibrate_partner if args.partner else calibrate
            result = run(args.config, args.port, args.samples, args.timeout, args.protocol)
            print(json.dumps(result))
            return 0
        result = probe(args.port, args.timeout, args.model, args.protocol)
        if args.json:
            print(json.dumps(result))
        else:
            print(f"{result['port']}: {result['firmware']}; proximity {result['proximity']}; "
                  f"wheel test {'ok' if result['motor_test']['ok'] else 'FAILED'}")
        if not result["motor_test"]["ok"]:
            raise ProbeFailed(f"the wheels did not turn as commanded (steps moved "
                              f"{result['motor_test']['steps_moved']}): check the battery and the motors")
    except (LinkError, p.ProtocolError, ConfigError, ProbeFailed) as exc:
        print(f"{args.command} failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{args.command} interrupted (wheels stopped)", file=sys.stderr)
        return 130
    except Exception as exc:       # no traceback for the operator: say what broke
        print(f"{args.command} failed: unexpected {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0
