"""Command line: `python -m chains run <experiment> ...`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import flag_types as ft
from .durations import seconds, seconds_list
from .flag_types import generation_count, positive_int
from .run_folders import RUN_RECORD, RunFolderError, check_writable, claimed, read_record, staged

EXPERIMENTS = ("vat", "pair", "chain", "long-chain", "emergence", "population", "thesis")


def add_bus_flag(parser, lab: bool = False) -> None:
    parser.add_argument("--bus", action="store_true",
                        help="run every component (world, controllers, observer) as a separate process "
                             "over Zenoh on loopback; same numbers, slower (docs/bus.md)")
    if lab:
        parser.add_argument("--lab", metavar="LAB_TOML",
                            help="run in the lab of this config: robots through the firmware bridge, the overhead "
                                 "tracker, homing resets (hw_configs/emulated_lab/lab.toml: a dry run; docs/lab.md)")
        parser.add_argument("--clock-scale", type=ft.positive_float, default=None, metavar="K",
                            help="with an emulated lab: run its clock K times faster than real time (default 1)")
        parser.add_argument("--zenoh-clients", metavar="DIR",
                            help="with --bus or --lab: run over a secured router (TLS, passwords, access control); "
                                 "DIR holds each user's client config, written by "
                                 "`python -m controller.bus_security lab-files` (docs/bus-security.md)")


RESUMABLE = ("chain", "long-chain", "thesis")


def experiment_module(experiment: str):
    import importlib

    return importlib.import_module(f".{ {'long-chain': 'chain'}.get(experiment, experiment)}_command", __package__)


def run_record(args) -> dict:
    """What `resume` needs to continue the run: its arguments and command line."""
    from .results import command_line

    return {"argv": sys.argv[1:] if getattr(args, "argv", None) is None else args.argv,
            "command_line": command_line(), "args": {k: v for k, v in vars(args).items() if k != "argv"}}


def finish(command, summary: dict, out) -> int:
    print(command.report(summary))
    print(f"wrote {Path(out) / 'summary.json'} and the files it lists")
    return 0


def run_experiment(args) -> int:
    """``run EXPERIMENT`` with checked flags: into a claimed folder (resumable) or a staged one (the rest)."""
    from argparse import Namespace

    from controller.state import StateError

    out = Path(args.out)
    check_lab_config(getattr(args, "lab", None))
    check_zenoh_clients(args)
    try:
        check_writable(out)
        command = experiment_module(args.experiment)
        params = ft.parse_assignments(args.set, getattr(command, "BASE_BRAIN", None))
        if getattr(command, "RESUMABLE", False):
            with claimed(out, run_record(args)):
                return finish(command, command.run(args, params), out)
        with staged(out) as work:
            summary = command.run(Namespace(**{**vars(args), "out": str(work)}), params)
    except RunFolderError as exc:
        raise SystemExit(f"error: {exc}") from None
    except StateError as exc:       # saving refuses a state that is no longer finite
        raise SystemExit(f"error: the run's neural states are invalid ({exc}): the brain constants "
                         f"{' '.join(args.set) or '(defaults)'} make the network diverge") from None
    except RuntimeError as exc:
        if not isinstance(exc, lab_and_bus_failures()):
            raise
        raise SystemExit(f"error: {exc}; {left_behind(args)}") from None
    return finish(command, summary, out)


def resume(args) -> int:
    from argparse import Namespace

    out = Path(args.dir)
    if not (out / RUN_RECORD).exists():
        raise SystemExit(f"error: {out / RUN_RECORD} not found: nothing to resume (only chain, long-chain and "
                         "thesis runs resume)")
    try:
        record = read_record(out)
        experiment = record["args"].get("experiment")
        if experiment not in RESUMABLE:
            raise RunFolderError(f"{out / RUN_RECORD}: not a chain, long-chain or thesis run")
        # a flag added since the run started takes its default
        run_args = Namespace(**{**vars(parse(["run", experiment, "--out", str(out)])), **record["args"]})
        run_args.out = args.dir
        run_args.no_progress = args.no_progress or run_args.no_progress
        run_args.command_line = record.get("command_line")
        run_args.resuming = True
        command = experiment_module(run_args.experiment)
        params = ft.parse_assignments(run_args.set, getattr(command, "BASE_BRAIN", None))
    except (RunFolderError, ValueError, AttributeError, TypeError) as exc:
        raise SystemExit(f"error: {out / RUN_RECORD}: cannot resume from it ({exc})") from None
    check_lab_config(getattr(run_args, "lab", None))      # the lab or router may have changed since
    check_zenoh_clients(run_args)
    return finish(command, command.run(run_args, params), out)


def check_lab_config(path) -> None:
    """A `--lab` config that cannot run is refused in one line before anything is created or started."""
    if path:
        from firmware_bridge.config import ConfigError
        from firmware_bridge.lab import load_runnable_lab
        try:
            load_runnable_lab(path, episodes=True)
        except ConfigError as exc:
            raise SystemExit(f"error: --lab {exc}") from None


def check_zenoh_clients(args) -> None:
    """`--zenoh-clients DIR` must come with --bus or --lab and hold a client config for every node's user."""
    folder = getattr(args, "zenoh_clients", None)
    if folder is None:
        return
    lab = getattr(args, "lab", None)
    if not (lab or getattr(args, "bus", False)):
        raise SystemExit("error: --zenoh-clients needs --bus or --lab (it names the users' client configs of a "
                         "secured router)")
    import zenoh

    from controller.bus_security import SecurityConfigError

    from .bus_stack import client_file_config, secured_clients
    try:
        folder = secured_clients(folder, ["lab", "tracker", "observer"] if lab else ["world", "observer"])
        zenoh.open(client_file_config(folder, "experiment")).close()     # the router is there and lets us in
    except (ValueError, SecurityConfigError) as exc:
        raise SystemExit(f"error: --zenoh-clients {exc}") from None
    except zenoh.ZError as exc:
        why = str(exc).split(" at /", 1)[0]
        raise SystemExit(f"error: --zenoh-clients {folder}: the router does not let experiment in: {why} "
                         "(router running? certificates, password: docs/bus-security.md)") from None


def brain_command(args) -> int:
    import math

    import zenoh

    from controller import state_io
    from controller.bus import BrainServiceError, get_brain, one_brain_key, session_config, set_brain
    from controller.state import StateError

    if not args.connect and not args.zenoh_config:
        raise SystemExit("error: give the Zenoh endpoint of the robot's controller or router with --connect "
                         "(or a Zenoh client config with --zenoh-config)")
    try:
        key = one_brain_key(args.key)
    except ValueError as exc:
        raise SystemExit(f"error: brain {args.action}: {exc}") from None
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise SystemExit(f"error: --timeout must be a positive number of seconds, got {args.timeout}")
    file = Path(args.file)
    if args.action == "get" and file.is_dir():
        raise SystemExit(f"error: cannot write {file}: it is a directory")
    if args.action == "set":
        try:
            data = file.read_bytes()
            state_io.from_bytes(data, source=str(file))            # refuse a bad file before sending it
        except OSError as exc:
            raise SystemExit(f"error: cannot read {file}: {exc.strerror or exc}") from None
        except StateError as exc:
            raise SystemExit(f"error: {exc}") from None
    try:
        if args.zenoh_config:
            from controller.bus_security import SecurityConfigError, load_config
            try:
                config = load_config(args.zenoh_config)
            except SecurityConfigError as exc:
                raise SystemExit(f"error: {exc}") from None
        else:
            config = session_config(mode="client", connect=args.connect)
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        why = str(exc).split(" at /", 1)[0]
        raise SystemExit(f"error: cannot connect to {', '.join(args.connect) or args.zenoh_config}: {why}") from None
    with session:
        try:
            if args.action == "get":
                data = get_brain(session, key, args.timeout)
                state_io.from_bytes(data, source=key)              # validate before writing
                try:
                    state_io.atomic_write_bytes(file, data)
                except OSError as exc:
                    raise SystemExit(f"error: cannot write {file}: {exc.strerror or exc}") from None
                print(f"wrote {file} ({len(data)} bytes) from {key}")
            else:
                answer = set_brain(session, key, data, args.timeout)
                print(f"{key}: new state applied (agent at tick {answer['ticks']})")
        except (BrainServiceError, StateError) as exc:
            raise SystemExit(f"error: {exc}") from None
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m chains", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run an experiment")
    exp = run.add_subparsers(dest="experiment", required=True)

    vat = exp.add_parser("vat", help="brain-in-a-vat learning test (thesis §4.1.3)")
    vat.add_argument("--runs", type=ft.run_count, default=10, help="independent runs (default 10)")
    vat.add_argument("--seed", type=ft.seed, default=0, help="seed of the first run; run i uses seed+i")
    vat.add_argument("--out", required=True, type=ft.non_empty_path, help="output directory")
    vat.add_argument("--rewarded", choices=("R", "L", "both"), default="R",
                     help="rewarded response (default R, as in the thesis; both = alternate)")
    vat.add_argument("--minutes", type=ft.finite_float, default=10.0, help="simulated minutes (default 10)")
    vat.add_argument("--no-learning", action="store_true", help="freeze the weights (baseline)")
    vat.add_argument("--set", action="append", type=ft.assignment, default=[], metavar="NAME=VALUE",
                     help="override a brain parameter (see docs/model.md)")
    vat.add_argument("--no-progress", action="store_true", help="no progress bar")

    pair = exp.add_parser("pair", help="isolated learner-expert pairs (thesis §4.2)")
    pair.add_argument("--runs", type=ft.run_count, default=10, help="independent pairs (default 10)")
    pair.add_argument("--t-learn", type=seconds_list, default=[12 * 60.0],
                      help="learning time(s), e.g. 12m or 5m,7m,10m,12m (default 12m)")
    pair.add_argument("--seed", type=ft.seed, default=0, help="seed of the first run; run i uses seed+i")
    pair.add_argument("--out", required=True, type=ft.non_empty_path, help="output directory")
    pair.add_argument("--expert", choices=("R", "L", "both"), default="both",
                      help="expert direction (default both: half R, half L)")
    pair.add_argument("--no-learning", action="store_true", help="freeze the learner's weights (baseline)")
    pair.add_argument("--t-reset", type=seconds, default=15.0, help="episode length (default 15s)")
    pair.add_argument("--da-reward", type=ft.finite_float, default=1.0, help="DA on a dance (default 1)")
    pair.add_argument("--da-punish", type=ft.finite_float, default=-0.5, help="DA on a crash (default -0.5)")
    pair.add_argument("--repeat-dance", type=seconds, default=None, metavar="DURATION",
                      help="reward a continuing dance again every DURATION (default 0.1s: every tick)")
    pair.add_argument("--workers", type=positive_int, default=1, help="worker processes (default 1)")
    pair.add_argument("--dask", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://scheduler:8786 (docs/scaling.md)")
    add_bus_flag(pair, lab=True)
    pair.add_argument("--no-render", dest="render", action="store_false", help="skip the episode GIF/PNG renderings")
    pair.add_argument("--set", action="append", type=ft.assignment, default=[], metavar="NAME=VALUE", help="override a brain parameter")
    pair.add_argument("--no-progress", action="store_true", help="no progress bar")
    from .population_command import add_arguments as population_arguments
    population_arguments(exp.add_parser("population", help="many learners in one arena (thesis §7.7.2)"))
    for name, help_text, generations, t_learn in (
            ("chain", "transmission chains (thesis Chapter 5)", 10, 12 * 60.0),
            ("long-chain", "long chains without an expert (thesis §6.2)", 50, 15 * 60.0)):
        chain = exp.add_parser(name, help=help_text)
        chain.add_argument("--runs", type=ft.run_count, default=10 if name == "chain" else 4,
                           help="independent chains")
        chain.add_argument("--generations", type=generation_count, default=generations,
                           help="generations per chain, counted as the thesis does: agents A0..A(N-1), "
                                "so N - 1 learners (default %(default)s)")
        chain.add_argument("--t-learn", type=seconds, default=t_learn, help="learning time per generation")
        chain.add_argument("--seed", type=ft.seed, default=0, help="seed of the first chain; chain i uses seed+i")
        chain.add_argument("--out", required=True, type=ft.non_empty_path, help="output directory")
        if name == "chain":
            chain.add_argument("--no-expert", action="store_true", help="agent 0 is a naive learner, not an expert")
            chain.add_argument("--initial", choices=("R", "L", "both"), default="both",
                               help="the expert's direction (default both: half R, half L)")
        else:
            chain.set_defaults(no_expert=True, initial=None)
        chain.add_argument("--t-reset", type=seconds, default=15.0, help="episode length (default 15s)")
        chain.add_argument("--da-reward", type=ft.finite_float, default=1.0)
        chain.add_argument("--da-punish", type=ft.finite_float, default=-0.5)
        chain.add_argument("--workers", type=positive_int, default=1, help="worker processes (default 1)")
        chain.add_argument("--dask", metavar="ADDRESS",
                           help="run on a Dask cluster, e.g. tcp://scheduler:8786 (docs/scaling.md)")
        add_bus_flag(chain, lab=True)
        chain.add_argument("--set", action="append", type=ft.assignment, default=[], metavar="NAME=VALUE", help="override a brain parameter")
        chain.add_argument("--no-progress", action="store_true", help="no progress bar")

    emergence = exp.add_parser("emergence", help="two naive learners discover dancing (thesis §6.1)")
    emergence.add_argument("--runs", type=ft.run_count, default=20, help="pairs (default 20)")
    emergence.add_argument("--t-learn", type=seconds, default=3600.0, help="interaction time (default 60m)")
    emergence.add_argument("--seed", type=ft.seed, default=0)
    emergence.add_argument("--out", required=True, type=ft.non_empty_path, help="output directory")
    emergence.add_argument("--threshold", type=ft.open_fraction, default=0.9,
                           help="discovered when the pair's mean R or L rate over 2 min exceeds this (Fig. 6.3: 0.8)")
    emergence.add_argument("--t-reset", type=seconds, default=15.0)
    emergence.add_argument("--da-reward", type=ft.finite_float, default=1.0)
    emergence.add_argument("--da-punish", type=ft.finite_float, default=-0.5)
    emergence.add_argument("--workers", type=positive_int, default=1, help="worker processes (default 1)")
    emergence.add_argument("--dask", metavar="ADDRESS", help="run on a Dask cluster (docs/scaling.md)")
    add_bus_flag(emergence)
    emergence.add_argument("--set", action="append", type=ft.assignment, default=[], metavar="NAME=VALUE")
    emergence.add_argument("--no-progress", action="store_true")

    parser.run_parsers = exp.choices          # name -> parser, for errors across flags (parse)
    thesis = exp.add_parser("thesis", help="every experiment of Chapters 4-6 and report.md")
    thesis.add_argument("--out", required=True, type=ft.non_empty_path, help="output directory")
    thesis.add_argument("--seed", type=ft.seed, default=0)
    thesis.add_argument("--scale", type=ft.thesis_scale, default=1.0, help="fraction of the thesis's run counts (default 1)")
    thesis.add_argument("--workers", type=positive_int, default=1)
    thesis.add_argument("--dask", metavar="ADDRESS")
    thesis.add_argument("--set", action="append", type=ft.assignment, default=[], metavar="NAME=VALUE")
    thesis.add_argument("--no-progress", action="store_true")

    brain = sub.add_parser("brain", help="get or set a robot controller's neural state over Zenoh")
    brain.add_argument("action", choices=("get", "set"))
    brain.add_argument("key", help="one robot's brain key, e.g. epuck/a0/r1/brain (no wildcards)")
    brain.add_argument("file", help="state file to write (get) or send (set)")
    brain.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                       help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    brain.add_argument("--zenoh-config", metavar="FILE",
                       help="a Zenoh client config (secured lab: TLS, user/password; hw_configs/zenoh/client.json5)")
    brain.add_argument("--timeout", type=float, default=5.0)

    resume = sub.add_parser("resume", help="continue an interrupted chain, long-chain or thesis run")
    resume.add_argument("dir", help="the --out directory of the interrupted run")
    resume.add_argument("--no-progress", action="store_true")

    pool = sub.add_parser("pool", help="several `run thesis` programmes (other seeds) side by side and pooled")
    pool.add_argument("dirs", nargs="+", metavar="DIR", help="`run thesis --out` directories")
    pool.add_argument("--out", metavar="FILE", type=ft.non_empty_path, help="write the markdown here (default: print it)")
    pool.add_argument("--allow-mixed", action="store_true",
                      help="pool programmes of different configurations (scale, brain constants), the "
                           "differences listed at the top of the report (default: refused)")

    bench = sub.add_parser("bench", help="speed of the pair simulation (see docs/performance.md)")
    bench.add_argument("--json", action="store_true", help="one JSON line")
    bench.add_argument("--repeats", type=positive_int, default=3)
    bench.add_argument("--bus", action="store_true",
                       help="instead: IR -> controller node -> wheel command latency over Zenoh on loopback")
    sub.add_parser("node", help="run one bus node: world, controller or observer (`python -m chains node -h`)",
                   add_help=False)
    sub.add_parser("diagnose", help="the mechanism of emergence (`python -m chains diagnose emergence -h`)",
                   add_help=False)
    return parser


def parse(argv: list[str], inner: bool = False):
    """The parsed command line, every flag checked alone and against the others (usage error: exit 2).

    ``inner``: a command inside a running one (`run thesis`), whose Ctrl-C the outer command reports."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command == "run":
            base = getattr(experiment_module(args.experiment), "BASE_BRAIN", None)
            problem = ft.check_run_flags(args, base)
            if problem:
                parser.run_parsers[args.experiment].error(problem)
        return args
    except KeyboardInterrupt:
        if inner:
            raise
        print("interrupted", file=sys.stderr)        # while loading the experiment's modules: nothing started
        raise SystemExit(130) from None


def dispatch(args) -> int:
    if args.command == "bench":
        from . import bench

        return bench.main(args)
    if args.command == "pool":
        from .pool_command import main as pool_main

        return pool_main(args)
    if args.command == "resume":
        return resume(args)
    if args.command == "brain":
        return brain_command(args)
    return run_experiment(args)


def left_behind(args) -> str:
    """Where a stopped command left its results."""
    out = getattr(args, "dir", None) or getattr(args, "out", None)
    resumable = args.command == "resume" or (args.command == "run" and args.experiment in RESUMABLE)
    if resumable and (Path(out) / RUN_RECORD).exists():
        return f"{out} keeps every finished step; continue with `python -m chains resume {out}`"
    if args.command == "run":
        return f"nothing was written to {out}"
    return ""


def interrupted(args) -> str:
    return f"interrupted: {left_behind(args)}" if left_behind(args) else "interrupted"


def lab_and_bus_failures() -> tuple:
    """What stops a --bus or --lab run midway: a node that no longer answers, a robot that needs a hand."""
    from controller.remote import BusError

    from .lab_pairs import LabError
    return BusError, LabError


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["node"]:
        from .nodes import main as node_main

        return node_main(argv[1:])
    if argv[:1] == ["diagnose"]:
        from .diagnose_command import main as diagnose_main

        return diagnose_main(argv[1:])
    args = parse(argv)
    try:
        return dispatch(args)
    except KeyboardInterrupt:
        print(interrupted(args), file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
