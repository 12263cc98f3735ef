"""Command line: `python -m chains run <experiment> ...`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import flag_types as ft
from .durations import seconds
from .flag_types import positive_int
from .run_folders import RUN_RECORD, RunFolderError, check_writable, read_record

EXPERIMENTS = ("vat", "pair", "chain", "long-chain", "emergence", "population", "thesis")
RESUMABLE = ("chain", "long-chain", "thesis")


def common_flags(runs: int | None, what: str) -> argparse.ArgumentParser:
    """The flags every experiment takes: how many ``what`` (None: no --runs), the first seed, where, the brain."""
    parent = argparse.ArgumentParser(add_help=False)
    if runs is not None:
        parent.add_argument("--runs", type=ft.run_count, default=runs, help=f"independent {what} (default {runs})")
    parent.add_argument("--seed", type=ft.seed, default=0, help="seed of the first run; run i uses seed+i")
    parent.add_argument("--out", required=True, type=ft.non_empty_path, help="output directory")
    parent.add_argument("--set", action="append", type=ft.assignment, default=[], metavar="NAME=VALUE",
                        help="override a brain constant (docs/model.md)")
    parent.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parent


def episode_flags(defaults) -> argparse.ArgumentParser:
    """The episode length and the observer's DA values of the embodied experiments."""
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument("--t-reset", type=seconds, default=defaults.t_reset_s, help="episode length (default 15s)")
    parent.add_argument("--da-reward", type=ft.finite_float, default=defaults.da_reward,
                        help="DA on a dance (default %(default)g)")
    parent.add_argument("--da-punish", type=ft.finite_float, default=defaults.da_punish,
                        help="DA on a crash (default %(default)g)")
    return parent


def execution_flags(bus: bool = True, lab: bool = False, pool: bool = True) -> argparse.ArgumentParser:
    """Where the runs execute: worker processes, a Dask cluster (``pool``: an experiment of many runs), the Zenoh
    bus, a lab (same numbers but the lab's)."""
    parent = argparse.ArgumentParser(add_help=False)
    if pool:
        parent.add_argument("--workers", type=positive_int, default=1, help="worker processes (default 1)")
        parent.add_argument("--dask", metavar="ADDRESS",
                            help="run on a Dask cluster, e.g. tcp://scheduler:8786 (docs/scaling.md)")
    if bus:
        parent.add_argument("--bus", action="store_true",
                            help="run every component (world, controllers, observer) as a separate process "
                                 "over Zenoh on loopback; same numbers, slower (docs/bus.md)")
    if lab:
        parent.add_argument("--lab", metavar="LAB_TOML",
                            help="run in the lab of this config: robots through the firmware bridge, the overhead "
                                 "tracker, homing resets (hw_configs/emulated_lab/lab.toml: a dry run; docs/lab.md)")
        parent.add_argument("--clock-scale", type=ft.positive_float, default=None, metavar="K",
                            help="with an emulated lab: run its clock K times faster than real time (default 1)")
        parent.add_argument("--zenoh-clients", metavar="DIR",
                            help="with --bus or --lab: run over a secured router (TLS, passwords, access control); "
                                 "DIR holds each user's client config, written by "
                                 "`python -m controller.bus.security lab-files` (docs/bus-security.md)")
    return parent


def experiment_module(experiment: str):
    import importlib

    return importlib.import_module(f".{ {'long-chain': 'chain'}.get(experiment, experiment)}_command", __package__)


def options_class(experiment: str):
    options = experiment_module(experiment).OPTIONS
    return options[experiment] if isinstance(options, dict) else options


def finish(command, summary: dict, out) -> int:
    print(command.report(summary))
    print(f"wrote {Path(out) / 'summary.json'} and the files it lists")
    return 0


def options_of(args):
    """The experiment options of parsed ``run`` flags (or of the --config file they name)."""
    if getattr(args, "options", None) is not None:
        return args.options
    command = experiment_module(args.experiment)
    return command.options(args, ft.parse_assignments(args.set, options_class(args.experiment).base_brain()))


def run_experiment(args) -> int:
    """``run EXPERIMENT`` (or ``run --config FILE``) with checked flags: the experiment function of its options."""
    from controller.state import StateError

    from . import experiments
    from .results import command_line

    out = Path(args.out)
    options = options_of(args)
    check_lab_config(getattr(options, "lab", None))
    check_zenoh_clients(options)
    try:
        check_writable(out)
        result = experiments.run(options, out, progress=not args.no_progress,
                                 command=command_line(getattr(args, "argv", None)))
    except RunFolderError as exc:
        raise SystemExit(f"error: {exc}") from None
    except StateError as exc:       # saving refuses a state that is no longer finite
        raise SystemExit(f"error: the run's neural states are invalid ({exc}): the brain constants "
                         f"{' '.join(args.set) or '(defaults)'} make the network diverge") from None
    except experiments.IncompleteRun as exc:     # the runs before the stop are written
        raise SystemExit(f"error: {exc}") from None
    except RuntimeError as exc:
        if not isinstance(exc, lab_and_bus_failures()):
            raise
        raise SystemExit(f"error: {exc}; {left_behind(args)}") from None
    return finish(experiment_module(options.experiment), result.summary, out)


def legacy_options(out: Path, record: dict):
    """The options of a run record written before run folders held experiment.toml (its parsed flags)."""
    from argparse import Namespace

    experiment = record["args"].get("experiment")
    if experiment not in RESUMABLE:
        raise RunFolderError(f"{out / RUN_RECORD}: not a chain, long-chain or thesis run")
    # a flag added since the run started takes its default
    args = Namespace(**{**vars(parse(["run", experiment, "--out", str(out)])), **record["args"]})
    return experiment_module(experiment).options(
        args, ft.parse_assignments(args.set, options_class(experiment).base_brain()))


def bring_up_to_date(out: Path, record: dict, options) -> None:
    """An older run folder gets the record of today and its experiment.toml, so that it resumes as any other."""
    from controller import state_io

    from . import experiments
    from .results import write_json

    write_json(out / RUN_RECORD, experiments.run_record(options, record.get("command_line")))
    state_io.atomic_write_bytes(out / experiments.EXPERIMENT_FILE, experiments.experiment_file(options))


def resume(args) -> int:
    from . import experiments

    out = Path(args.dir)
    if not (out / RUN_RECORD).exists():
        raise SystemExit(f"error: {out / RUN_RECORD} not found: nothing to resume (only chain, long-chain and "
                         "thesis runs resume)")
    try:
        record = read_record(out)
        if (out / experiments.EXPERIMENT_FILE).exists():
            options = experiments.read_experiment_file(out / experiments.EXPERIMENT_FILE)
            if not options.resumable:
                raise RunFolderError(f"{out / RUN_RECORD}: not a chain, long-chain or thesis run")
        else:
            options = legacy_options(out, record)
    except (RunFolderError, ValueError, AttributeError, TypeError) as exc:
        raise SystemExit(f"error: {out / RUN_RECORD}: cannot resume from it ({exc})") from None
    check_lab_config(getattr(options, "lab", None))      # the lab or router may have changed since
    check_zenoh_clients(options)
    if not (out / experiments.EXPERIMENT_FILE).exists():
        bring_up_to_date(out, record, options)
    try:
        result = experiments.run(options, out, progress=not args.no_progress, command=record.get("command_line"))
    except RunFolderError as exc:
        raise SystemExit(f"error: {exc}") from None
    return finish(experiment_module(options.experiment), result.summary, out)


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

    from controller.bus.security import SecurityConfigError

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
    from controller.bus.session import BrainServiceError, get_brain, one_brain_key, session_config, set_brain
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
            from controller.bus.security import SecurityConfigError, load_config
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
    run.add_argument("--config", metavar="FILE",
                     help="run the experiment of this TOML file (a run folder's experiment.toml reruns that run; "
                          "docs/api.md); with --out, instead of an experiment's name and flags")
    run.add_argument("--out", dest="config_out", type=ft.non_empty_path, metavar="DIR",
                     help="with --config: the output directory")
    run.add_argument("--no-progress", dest="config_no_progress", action="store_true", help="with --config: no progress bar")
    exp = run.add_subparsers(dest="experiment")
    from .experiments import ChainOptions, EmergenceOptions, LongChainOptions, PairOptions, VatOptions
    from . import chain_command, emergence_command, pair_command, population_command, thesis_command, vat_command

    vat = exp.add_parser("vat", help=vat_command.HELP, parents=[common_flags(VatOptions.runs, "runs")])
    vat_command.add_flags(vat)
    pair = exp.add_parser("pair", help=pair_command.HELP, parents=[
        common_flags(PairOptions.runs, "pairs"), episode_flags(PairOptions), execution_flags(lab=True)])
    pair_command.add_flags(pair)
    for name, defaults in (("chain", ChainOptions), ("long-chain", LongChainOptions)):
        chain = exp.add_parser(name, help=chain_command.HELP[name], parents=[
            common_flags(defaults.runs, "chains"), episode_flags(defaults), execution_flags(lab=True)])
        chain_command.add_flags(chain, name)
    emergence = exp.add_parser("emergence", help=emergence_command.HELP, parents=[
        common_flags(EmergenceOptions.runs, "pairs"), episode_flags(EmergenceOptions), execution_flags()])
    emergence_command.add_flags(emergence)
    population = exp.add_parser("population", help=population_command.HELP, parents=[
        common_flags(None, ""), execution_flags(lab=True, pool=False)])
    population_command.add_flags(population)
    thesis = exp.add_parser("thesis", help=thesis_command.HELP, parents=[common_flags(None, ""),
                                                                        execution_flags(bus=False)])
    thesis_command.add_flags(thesis)
    parser.run_parsers = exp.choices          # name -> parser, for errors across flags (parse)
    parser.run_parser = run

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

    ``inner``: a command inside a running one, whose Ctrl-C the outer command reports."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command == "run":
            check_run(parser, args)
        return args
    except KeyboardInterrupt:
        if inner:
            raise
        print("interrupted", file=sys.stderr)        # while loading the experiment's modules: nothing started
        raise SystemExit(130) from None


def check_run(parser, args) -> None:
    """`run EXPERIMENT FLAGS` checked across its flags, or `run --config FILE --out DIR` with the file's options
    loaded (``args.options``); a usage error otherwise."""
    if args.experiment is not None:
        if args.config or args.config_out or args.config_no_progress:
            parser.run_parser.error("--config replaces an experiment and its flags: give one or the other")
        problem = ft.check_run_flags(args, options_class(args.experiment).base_brain())
        if problem:
            parser.run_parsers[args.experiment].error(problem)
        try:
            options_of(args)                     # what only the options can judge (a population's arena)
        except ValueError as exc:
            parser.run_parsers[args.experiment].error(str(exc))
        return
    if not args.config:
        parser.run_parser.error(f"give an experiment ({', '.join(EXPERIMENTS)}) or --config FILE")
    if not args.config_out:
        parser.run_parser.error("--config needs --out DIR")
    from .experiments import read_experiment_file
    try:
        args.options = read_experiment_file(args.config)
    except ValueError as exc:
        parser.run_parser.error(f"--config {exc}")
    args.experiment, args.out, args.no_progress, args.set = (args.options.experiment, args.config_out,
                                                             args.config_no_progress, [])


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
    from controller.bus.remote import BusError

    from .lab_pairs import LabError
    from .rig import RunInterrupted
    return BusError, LabError, RunInterrupted


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["node"]:
        from .nodes import main as node_main

        return node_main(argv[1:])
    if argv[:1] == ["diagnose"]:
        from .diagnose_command import main as diagnose_main

        return diagnose_main(argv[1:])
    args = parse(argv)
    args.argv = argv
    try:
        return dispatch(args)
    except KeyboardInterrupt:
        print(interrupted(args), file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
