"""`python -m firmware_bridge probe|calibrate|emulate`: is this robot there and working; measure its IR
baseline; an emulated robot to connect to.

probe: connects, prints the firmware version, the 8 proximity values and the result of a short
wheel test (the step counters must move the commanded way), leaves the wheels stopped.
calibrate: with nothing in the robot's IR range, reads N proximity samples and writes the
per-sensor median into the robot's TOML file as [calibration] ir_baseline.
emulate: an emulated e-puck1 or e-puck2 on a pseudo-terminal (``--can``: an e-puck2 Aseba node on
python-can's serial interface over a pseudo-terminal pair), with the emulator's fault switches; prints
where to connect and runs until Ctrl-C (firmware_bridge/emulators/serve.py).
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
    em = sub.add_parser("emulate", help="an emulated robot on a pseudo-terminal, until Ctrl-C")
    em.add_argument("--model", choices=MODELS, default="e-puck1")
    em.add_argument("--protocol", choices=PROTOCOLS, default="binary",
                    help="the probe command printed (the emulator answers both, as the firmware does)")
    em.add_argument("--can", action="store_true", help="an e-puck2 Aseba node on CAN (python-can serial interface)")
    em.add_argument("--node-id", type=int, default=42, help="--can: the Aseba node id (default 42)")
    em.add_argument("--firmware", choices=("exposed", "stock"), default="exposed",
                    help="--can: 'stock' describes no proximity or motor variables, as the published firmware")
    em.add_argument("--seed", type=int, default=0)
    em.add_argument("--lose-replies", type=_probability, default=0.0, metavar="P", help="lose each reply with P")
    em.add_argument("--garble", type=_probability, default=0.0, metavar="P", help="garble each reply with P")
    em.add_argument("--delay-s", type=float, default=0.0, metavar="S", help="each reply S seconds late")
    em.add_argument("--lose-first", action="store_true", help="serial: drop the first command (Bluetooth)")
    em.add_argument("--drop-after", type=int, metavar="N", help="serial: the link drops after N commands")
    em.add_argument("--stuck-wheels", action="store_true", help="serial: speeds taken, wheels still (flat battery)")
    args = parser.parse_args(argv)
    if args.command == "emulate":
        return emulate(parser, args)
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


def _probability(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be a probability in 0..1, got {text}")
    return value


SERIAL_ONLY = ("lose_first", "drop_after", "stuck_wheels")


def emulate(parser, args) -> int:
    from .emulators import serve

    if args.delay_s < 0:
        parser.error("--delay-s must be >= 0")
    faults = {"lose_replies": args.lose_replies, "garble": args.garble, "delay_s": args.delay_s}
    if args.can:
        if args.model != "e-puck2":
            parser.error("--can: only e-puck2s have their Aseba VM on CAN; give --model e-puck2")
        given = [f"--{name.replace('_', '-')}" for name in SERIAL_ONLY if getattr(args, name)]
        if given:
            parser.error(f"{given[0]}: a fault of the serial emulator, not of the CAN one")
        if not 0 <= args.node_id <= 255:
            parser.error(f"--node-id: Aseba CAN node ids are 0..255, got {args.node_id}")
        parts, lines = serve.can_robot(args.node_id, args.seed, {**faults, "firmware": args.firmware})
    else:
        if args.firmware != "exposed" or args.node_id != 42:
            parser.error("--firmware and --node-id are options of the CAN emulator: add --can")
        faults.update({name: getattr(args, name) for name in SERIAL_ONLY})
        parts, lines = serve.serial_robot(args.model, args.protocol, args.seed, faults)
    serve.run_until_interrupted(parts if isinstance(parts, tuple) else (parts,), lines,
                                lambda line: print(line, flush=True))
    return 0
