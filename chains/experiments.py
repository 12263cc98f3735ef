"""The experiments as Python functions: typed options in, the summary and the results in memory out.

    from chains import experiments

    result = experiments.pair(experiments.PairOptions(runs=4, t_learn_s=(120.0,), render=False), out="results/pair")
    result.summary["mean_final_success"]          # what results/pair/summary.json holds

Every function takes its experiment's options (a frozen dataclass, checked when made: a bad value is a
``ValueError`` naming the field) and, given ``out``, writes the run folder docs/files.md describes, with
``experiment.toml`` (``python -m chains run --config FOLDER/experiment.toml --out NEW`` reruns it); without
``out`` the files go to a temporary folder that is removed on return. ``out`` is never overwritten: vat, pair and
emergence need an absent or empty folder, chain, long-chain and thesis re-enter only the same run (which resumes
it). The command line (`python -m chains run ...`) parses its flags into these options and calls these functions.
Durations are in seconds (the options' ``_s`` fields), whole numbers of the 0.1 s control tick.
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
import tomllib
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

import msgspec
import tomli_w

from controller.params import BrainParams
from controller.state_io import atomic_write_bytes

from . import flag_types as ft
from . import results
from .durations import label, seconds
from .rig import RunInterrupted
from .run_folders import RUN_RECORD, check_writable, claimed, staged

if TYPE_CHECKING:        # the simulator and the brain load when an experiment runs, not when its flags are parsed
    from controller.brain import Brain
    from controller.state import NeuralState

    from .chain import Chain
    from .emergence import Discovery
    from .pair import PairConfig, PairRun
    from .population import Population
    from .vat import VatRun

EXPERIMENT_FILE = "experiment.toml"
SIDES = ("R", "L", "both")
# each option's value is judged by the type function of its command-line flag (chains/flag_types.py), so a value
# is refused alike wherever it is given
VALUE_CHECKS = {"runs": ft.run_count, "seed": ft.seed, "minutes": ft.finite_float, "t_learn_s": seconds,
                "t_reset_s": seconds, "repeat_dance_s": seconds, "threshold": ft.open_fraction,
                "da_reward": ft.finite_float, "da_punish": ft.finite_float, "generations": ft.generation_count,
                "workers": ft.positive_int, "scale": ft.thesis_scale, "clock_scale": ft.positive_float,
                "agents": ft.positive_int, "hours": ft.positive_float, "lifetime_s": seconds, "sample_s": seconds}
CHOICES = {"rewarded": SIDES, "expert": SIDES, "initial": SIDES, "spawn": ("random", "replace", "edge")}


def _check(options) -> None:
    """Every option's value, and the options together; ValueError names the first field that is wrong."""
    for f in dataclasses.fields(options):
        value = getattr(options, f.name)
        if value is None or f.name == "brain":
            continue
        try:
            if f.name in CHOICES and value not in CHOICES[f.name]:
                raise argparse.ArgumentTypeError(f"must be one of {', '.join(CHOICES[f.name])}, got {value!r}")
            if f.name in VALUE_CHECKS:
                values = value if isinstance(value, tuple) else (value,)
                for v in values:
                    if isinstance(v, bool) or not isinstance(v, (int, float)):
                        raise argparse.ArgumentTypeError(f"expected a number, got {v!r}")
                    VALUE_CHECKS[f.name](repr(v))
                if not values or len(set(values)) < len(values):
                    raise argparse.ArgumentTypeError("give each duration once, at least one")
        except argparse.ArgumentTypeError as exc:
            raise ValueError(f"{f.name}: {exc}") from None
    if options.brain is not None and not isinstance(options.brain, BrainParams):
        raise ValueError(f"brain: expected a controller.params.BrainParams or None, got {options.brain!r}")
    if options.brain is not None and (problem := ft.brain_problem(options.brain)):
        raise ValueError(f"brain: {problem}")
    if problem := ft.problem_across(options):
        raise ValueError(problem)


@dataclass(frozen=True)
class _Options:
    experiment: ClassVar[str]
    resumable: ClassVar[bool] = False          # works in its folder, checkpointed; re-entering it resumes

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):          # 120 and 120.0 seconds: the same run, the same summary bytes
            value = getattr(self, f.name)
            if f.type in ("float", "float | None") and type(value) is int:
                object.__setattr__(self, f.name, float(value))
            elif f.type == "tuple[float, ...]" and isinstance(value, tuple):
                object.__setattr__(self, f.name, tuple(float(v) if type(v) is int else v for v in value))
        _check(self)

    @classmethod
    def base_brain(cls) -> BrainParams:
        """The constants ``brain=None`` stands for: the one brain of every experiment (controller/params.py)."""
        return BrainParams()

    def brain_params(self) -> BrainParams:
        """The brain constants of the run: ``brain``, or the experiment's own."""
        return self.base_brain() if self.brain is None else self.brain


@dataclass(frozen=True)
class VatOptions(_Options):
    """`run vat` (thesis §4.1.3): ``runs`` brains stimulated 0.5 s on / 0.5 s off for ``minutes``, rewarded 3 s
    after each ``rewarded`` response ("R", "L", or "both": R for even runs, L for odd ones), run i with seed+i."""
    experiment: ClassVar[str] = "vat"
    runs: int = 10
    seed: int = 0
    rewarded: str = "R"
    minutes: float = 10.0
    learning: bool = True          # False: the weights stay frozen (a baseline)
    brain: BrainParams | None = None


@dataclass(frozen=True)
class _Bus(_Options):
    workers: int = 1               # worker processes (the same numbers as one)
    dask: str | None = None        # a Dask scheduler's address instead (docs/scaling.md)
    bus: bool = False              # every component a separate process over Zenoh on loopback (docs/bus.md)


@dataclass(frozen=True)
class _Lab(_Bus):
    lab: str | None = None         # a lab.toml: robots through the firmware bridge, the tracker, homing (docs/lab.md)
    clock_scale: float | None = None    # an emulated lab's clock this many times faster than real time (default 1)
    zenoh_clients: str | None = None    # over a secured router: the folder of the users' client configs


@dataclass(frozen=True)
class PairOptions(_Lab):
    """`run pair` (thesis §4.2): ``runs`` learner-expert pairs (``expert`` "R", "L" or "both": alternating) for each
    learning time of ``t_learn_s``, reset every ``t_reset_s``; DA ``da_reward`` on a dance, ``da_punish`` on a crash,
    a continuing dance judged again every ``repeat_dance_s`` (None: once per interaction, its DA latched: PAIR_TASK)."""
    experiment: ClassVar[str] = "pair"
    runs: int = 10
    seed: int = 0
    t_learn_s: tuple[float, ...] = (720.0,)
    expert: str = "both"
    learning: bool = True
    t_reset_s: float = 15.0
    da_reward: float = 1.0
    da_punish: float = -0.5
    repeat_dance_s: float | None = None
    render: bool = True            # the first and last episode of run 0 as GIF and PNG strip
    brain: BrainParams | None = None

    def __post_init__(self) -> None:
        times = self.t_learn_s
        object.__setattr__(self, "t_learn_s", tuple(times) if isinstance(times, (list, tuple)) else (times,))
        super().__post_init__()


@dataclass(frozen=True)
class ChainOptions(_Lab):
    """`run chain` (thesis Chapter 5): ``runs`` transmission chains of ``generations`` agents (A0 and generations - 1
    learners), each generation learning ``t_learn_s``; A0 an expert of direction ``initial`` ("both": alternating),
    or a naive learner with ``no_expert``."""
    experiment: ClassVar[str] = "chain"
    resumable: ClassVar[bool] = True
    runs: int = 10
    seed: int = 0
    generations: int = 10
    t_learn_s: float = 720.0
    no_expert: bool = False
    initial: str | None = "both"
    t_reset_s: float = 15.0
    da_reward: float = 1.0
    da_punish: float = -0.5
    brain: BrainParams | None = None


@dataclass(frozen=True)
class LongChainOptions(ChainOptions):
    """`run long-chain` (thesis §6.2): chains without an expert, 50 generations of 15 min by default."""
    experiment: ClassVar[str] = "long-chain"
    runs: int = 4
    generations: int = 50
    t_learn_s: float = 900.0
    no_expert: bool = True
    initial: str | None = None


@dataclass(frozen=True)
class EmergenceOptions(_Bus):
    """`run emergence` (thesis §6.1): ``runs`` pairs of naive learners for ``t_learn_s``; a pair has discovered
    dancing when its mean R or L rate over 2 minutes exceeds ``threshold`` (docs/metrics.md)."""
    experiment: ClassVar[str] = "emergence"
    runs: int = 20
    seed: int = 0
    t_learn_s: float = 3600.0
    threshold: float = 0.9
    rates: str = "10 responses"     # an agent's rate over its last 10 responses or 20 episodes (chains.emergence.RATES)
    t_reset_s: float = 15.0
    da_reward: float = 1.0
    da_punish: float = -0.5
    brain: BrainParams | None = None


@dataclass(frozen=True)
class ThesisOptions(_Options):
    """`run thesis`: every experiment of Chapters 4-6 at ``scale`` of the thesis's run counts, and report.md;
    ``seed``, ``brain`` and the execution apply to every sub-experiment (chains.thesis.plan)."""
    experiment: ClassVar[str] = "thesis"
    resumable: ClassVar[bool] = True
    seed: int = 0
    scale: float = 1.0
    workers: int = 1
    dask: str | None = None
    brain: BrainParams | None = None


@dataclass(frozen=True)
class PopulationOptions(_Options):
    """`run population` (thesis §7.7.2): ``agents`` learners in one arena (``arena_size`` m, None: 1 m² per agent)
    for ``hours``, each living ``lifetime_s`` and replaced by a naive learner placed by ``spawn`` ("random",
    "replace", "edge"); ``experts``: the first agents are rule-based experts, e.g. (("R", 2),); the population is
    sampled every ``sample_s`` (chains/population.py, docs/populations.md)."""
    experiment: ClassVar[str] = "population"
    agents: int = 10
    seed: int = 0
    hours: float = 1.0
    lifetime_s: float = 24 * 60.0
    spawn: str = "random"
    arena_size: tuple[float, ...] | None = None
    experts: tuple[tuple[str, int], ...] = ()
    sample_s: float = 30.0
    render: bool = True            # shares.png, map.png and population.gif
    brain: BrainParams | None = None
    bus: bool = False              # every robot's agent in its own controller node, over Zenoh (docs/bus.md)
    lab: str | None = None         # a lab.toml: the lab's robots; newcomers replace brains in place (spawn "replace")
    clock_scale: float | None = None    # an emulated lab's clock this many times faster than real time (default 1)
    zenoh_clients: str | None = None    # over a secured router: the folder of the users' client configs

    def __post_init__(self) -> None:
        super().__post_init__()
        self.config()                  # the population's own checks
        if self.lab is not None and self.spawn != "replace":
            raise ValueError(f"spawn: a lab cannot move its robots by hand: a newcomer is a new brain on a robot "
                             f"where it stands (--spawn replace), not {self.spawn!r}")

    def config(self):
        """The chains.population.PopulationConfig of these options."""
        from .population import PopulationConfig
        return PopulationConfig(n_agents=self.agents, arena_size=self.arena_size, lifetime_s=self.lifetime_s,
                                duration_s=round(self.hours * 3600.0, 1), spawn=self.spawn,
                                experts=tuple(tuple(e) for e in self.experts), sample_s=self.sample_s)


OPTIONS = {cls.experiment: cls for cls in (VatOptions, PairOptions, ChainOptions, LongChainOptions,
                                           EmergenceOptions, PopulationOptions, ThesisOptions)}


class IncompleteRun(RuntimeError):
    """A run whose rig stopped midway (a lab robot that needs a hand): the runs completed before were written,
    marked incomplete in the summary's warnings."""


@dataclass
class Result:
    """What an experiment function returns: the summary and, in its subclass, the results in memory."""
    summary: dict                  # what the run folder's summary.json holds
    folder: Path | None            # the run folder (None: run without ``out``)


@dataclass
class VatResult(Result):
    """``experiments.vat``'s result."""
    runs: list[VatRun]             # per run: responses, weights over time, when w_max was reached
    brain: Brain                   # the batch of brains at the end (one row per run)


@dataclass
class PairCondition:
    """One learning time of a pair experiment."""
    t_learn_s: float
    summary: dict                  # the summary.json of this learning time (its sub-folder in a sweep)
    runs: list[PairRun]            # per pair: responses, judged outcomes, success after each episode
    state: NeuralState             # every brain's final state, in robot order


@dataclass
class PairResult(Result):
    """``experiments.pair``'s result; ``summary`` is the sweep's when there are several learning times."""
    conditions: list[PairCondition]     # one per learning time, in the order of ``t_learn_s``


@dataclass
class ChainResult(Result):
    """``experiments.chain``'s and ``long_chain``'s result."""
    chains: list[Chain]            # per chain its agents (rates, success, weight ratio, final neural state)


@dataclass
class EmergenceResult(Result):
    """``experiments.emergence``'s result."""
    discoveries: list[Discovery]   # per pair: when (s, None: never) and in which direction it discovered dancing
    runs: list[PairRun]


@dataclass
class PopulationResult(Result):
    """``experiments.population``'s result."""
    population: Population         # every agent's life, the samples, snapshots and interactions, final states


@dataclass
class ThesisResult(Result):
    """``experiments.thesis``'s result."""
    summaries: dict[str, dict]     # each sub-experiment's summary, by its sub-folder


# ---- the experiment file --------------------------------------------------------------------------------------

def experiment_table(options) -> dict:
    """The options as the experiment file holds them: ``experiment`` and every field that is set, the brain's
    constants resolved (so the file reruns the same brain whatever the defaults become)."""
    table = {"experiment": options.experiment}
    execution = {f.name for f in dataclasses.fields(_Lab)} - {f.name for f in dataclasses.fields(_Options)}
    for f in sorted(dataclasses.fields(options), key=lambda f: f.name in execution):
        value = getattr(options, f.name)
        if f.name == "brain":
            value = options.brain_params().to_dict()
        if value is None:
            if f.default is not None:
                raise ValueError(f"{f.name}: None cannot be written to TOML and is not the default")
            continue
        table[f.name] = list(value) if isinstance(value, tuple) else value
    return table


def experiment_file(options) -> bytes:
    """The TOML text of the experiment file of ``options``."""
    return (f"# python -m chains run --config THIS_FILE --out NEW_FOLDER reruns this {options.experiment} experiment "
            "(docs/api.md)\n" + tomli_w.dumps(experiment_table(options))).encode()


def options_from_table(table: dict, source: str = "experiment file"):
    """The options an experiment table (``experiment_table``, a parsed experiment file) names; ValueError
    naming ``source`` and the key for anything unknown, mistyped or out of range."""
    table = dict(table)
    name = table.pop("experiment", None)
    if name not in OPTIONS:
        raise ValueError(f"{source}: experiment = {name!r}: must be one of {', '.join(OPTIONS)}")
    cls = OPTIONS[name]
    known = {f.name for f in dataclasses.fields(cls)}
    if unknown := sorted(set(table) - known):
        raise ValueError(f"{source}: unknown key(s) {', '.join(unknown)} for {name}; known: {', '.join(sorted(known))}")
    brain = table.get("brain")
    if isinstance(brain, dict) and (unknown := sorted(set(brain) - {f.name for f in dataclasses.fields(BrainParams)})):
        raise ValueError(f"{source}: brain: unknown brain constant(s) {', '.join(unknown)} (docs/model.md)")
    try:
        return msgspec.convert(table, cls)
    except msgspec.ValidationError as exc:
        message, _, where = str(exc).partition(" - at `$.")
        key = where.rstrip("`").replace("[", ".").replace("]", "")
        raise ValueError(f"{source}: {key + ': ' if key else ''}{message}") from None


def read_experiment_file(path) -> object:
    """The options of an experiment file (``experiment.toml`` of a run folder, or one written by hand)."""
    path = Path(path)
    try:
        table = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ValueError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a TOML file ({exc})") from None
    return options_from_table(table, str(path))


# ---- run folders ---------------------------------------------------------------------------------------------

def run_record(options, command: str | None) -> dict:
    """The run.json of a resumable run: what identifies it when its folder is entered again."""
    table = experiment_table(options)
    return {"command_line": command, "args": table}


@contextmanager
def _run_folder(options, out, command: str | None):
    """Yield the folder to write the run into: a temporary one (no ``out``), ``out`` claimed (resumable runs) or a
    hidden sibling renamed to ``out`` once complete (the rest); the experiment file is written first."""
    if out is None:
        with tempfile.TemporaryDirectory(prefix=f"{options.experiment}-") as work:
            atomic_write_bytes(Path(work) / EXPERIMENT_FILE, experiment_file(options))
            yield Path(work)
        return
    out = Path(out)
    check_writable(out)
    if options.resumable:
        with claimed(out, run_record(options, command), {EXPERIMENT_FILE: experiment_file(options)}) as folder:
            yield folder
        return
    with staged(out) as work:
        atomic_write_bytes(work / EXPERIMENT_FILE, experiment_file(options))
        yield work


def _progress(enabled: bool, total: int, what: str):
    from .progress import progress_bar
    return progress_bar(total, what, enabled=enabled)


# ---- the experiments -------------------------------------------------------------------------------------------

def vat(options: VatOptions | None = None, out=None, *, progress: bool = False, command: str | None = None) -> VatResult:
    """Brains in a vat (thesis §4.1.3); the summary has per run its last minute's rates, when a weight first
    reached w_max and the final weights (docs/files.md). ``command``: the command line to record (None from Python)."""
    options = VatOptions() if options is None else options
    from . import vat as vat_runs
    from .vat import VatConfig

    params = options.brain_params()
    config = VatConfig(minutes=options.minutes, learning=options.learning)
    seeds = [options.seed + i for i in range(options.runs)]
    with _run_folder(options, out, command) as folder:
        with _progress(progress, round(config.minutes * 60 / params.tick_s), f"vat x{options.runs}") as update:
            runs, brain = vat_runs.run_vat(seeds, results.directions(options.rewarded, options.runs), config, params,
                                           progress=update)
        config_record = vat_runs.config_of(config, params, brain, options.runs, options.rewarded)
        summary = vat_runs.summarise(runs, brain, config, {**results.header("vat", command, config_record),
                                                           "seed": options.seed})
        vat_runs.write_files(folder, summary, runs, brain, config)
    return VatResult(summary, None if out is None else Path(out), runs, brain)


def pair_config(options, t_learn_s: float) -> PairConfig:
    """The PairConfig of one learning time of pair, chain or emergence options."""
    from .pair import PAIR_TASK, PairConfig

    repeat = getattr(options, "repeat_dance_s", None)
    task = dataclasses.replace(PAIR_TASK, da_reward=options.da_reward, da_punish=options.da_punish,
                               repeat_dance_s=PAIR_TASK.repeat_dance_s if repeat is None else repeat)
    return PairConfig(t_learn_s=t_learn_s, t_reset_s=options.t_reset_s, learning=getattr(options, "learning", True),
                      task=task)


def pair(options: PairOptions | None = None, out=None, *, progress: bool = False,
         command: str | None = None) -> PairResult:
    """Isolated learner-expert pairs (thesis §4.2) at each learning time; the summary has the mean and sd of the
    final success and per run the learner's response per episode (docs/files.md). With several learning times, one
    sub-folder each and a summary of the sweep."""
    options = PairOptions() if options is None else options
    from controller.network import dancer_network

    from . import pair_figures, pair_summary
    from .batches import run_condition
    from .executors import executor

    params = options.brain_params()
    seeds = [options.seed + i for i in range(options.runs)]
    experts = results.directions(options.expert, options.runs)
    conditions, stopped = [], None
    with _run_folder(options, out, command) as folder, executor(options.workers, options.dask) as (pool, chunks), \
            _progress(progress, sum(round(t / 0.1) for t in options.t_learn_s), f"pair x{options.runs}") as update:
        for t_learn in options.t_learn_s:
            config = pair_config(options, t_learn)
            n_episodes = round(t_learn / options.t_reset_s + 0.4999)
            record = [(0, 0), (0, n_episodes - 1)] if options.render else []
            try:
                runs, state, recordings = run_condition(seeds, experts, config, params, pool, chunks, update, record,
                                                        bus=options.bus, lab=options.lab,
                                                        clock_scale=options.clock_scale or 1.0,
                                                        clients=options.zenoh_clients)
            except RunInterrupted as exc:       # a lab robot needing a hand at run k: runs 0..k-1 are whole
                runs, state, recordings, stopped = exc.runs, exc.finals.state, [], exc
            sub = folder if len(options.t_learn_s) == 1 else folder / f"t_learn_{label(t_learn)}"
            config_record = {
                "pair": {k: v for k, v in dataclasses.asdict(config).items() if k not in ("task", "action")},
                "task": dataclasses.asdict(config.task), "action": dataclasses.asdict(config.action),
                "brain": params.to_dict(), "runs": options.runs, "expert": options.expert, "workers": options.workers}
            header = {**results.header("pair", command, config_record), "seed": options.seed}
            note = [f"incomplete: {len(runs)} of {options.runs} runs; the rig stopped: {stopped.__cause__}"] if stopped else []
            summary = pair_summary.write_condition(sub, runs, state, recordings, config, params, dancer_network(),
                                                   header, note)
            conditions.append(PairCondition(t_learn, summary, runs, state))
            if stopped:
                break
        summary = conditions[0].summary
        if len(conditions) > 1:
            summary = {**results.header("pair", command, None), "seed": options.seed, "conditions": [
                {k: c.summary[k] for k in ("t_learn_s", "mean_final_success", "std_final_success", "warnings")}
                for c in conditions]}
            del summary["config"]
            results.write_json(folder / "summary.json", summary)
            pair_figures.success_vs_time_figure(summary["conditions"], folder / "success_vs_t_learn.png")
    if stopped:
        raise IncompleteRun(f"{stopped.__cause__}: the rig stopped after {len(conditions[-1].runs)} complete run(s) of "
                            f"{options.runs}; they are in {out if out is not None else 'the result'} (its summary "
                            "says so in warnings)")
    return PairResult(summary, None if out is None else Path(out), conditions)


def chain(options: ChainOptions | None = None, out=None, *, progress: bool = False,
          command: str | None = None) -> ChainResult:
    """Transmission chains (thesis Chapter 5; LongChainOptions: §6.2), checkpointed after every generation: ``out``
    holding an interrupted run of the same options resumes it. The summary has the fail rate by generation, the
    half-life, inheritance R², society type and per chain its agents (docs/files.md)."""
    options = ChainOptions() if options is None else options
    from . import chain_summary as files
    from .bus_pairs import bus_stack
    from .chain import advance_chains, new_chains
    from .executors import executor

    params = options.brain_params()
    seeds = [options.seed + i for i in range(options.runs)]
    initials = [None] * options.runs if options.no_expert else results.directions(options.initial, options.runs)
    config = pair_config(options, options.t_learn_s)
    re_entered = out is not None and (Path(out) / RUN_RECORD).exists()
    with _run_folder(options, out, command) as folder:
        chains, teachers = new_chains(seeds, initials)
        done = 0
        resumed = files.load_checkpoint(folder)
        if resumed is not None:
            done, chains = resumed
            teachers = [c.agents[-1].state for c in chains]
        elif re_entered:                        # resuming a run that had finished no generation
            print(f"{folder}: no checkpoint (no generation had finished): starting at generation 1", flush=True)
        per_generation = round(options.t_learn_s / 0.1)
        with executor(options.workers, options.dask) as (pool, chunks), \
                bus_stack(options.bus, options.runs, config, options.lab, options.clock_scale or 1.0,
                          options.zenoh_clients) as stack, \
                _progress(progress, per_generation * (options.generations - 1),
                          f"{options.experiment} x{options.runs}") as update:
            update(per_generation * done)
            for g in range(done + 1, options.generations):      # thesis §5.1: N generations = A0 + N - 1 learners
                advance_chains(chains, teachers, g, config, params, pool, chunks, stack=stack)
                if stack is not None:
                    files.archive_outgoing(folder, stack)
                files.save_checkpoint(folder, g, chains, params)
                update(per_generation)
        header = {**results.header(options.experiment, command, files.config_of(options, config, params)),
                  "seed": options.seed}
        summary = files.summarise(chains, config, header)
        files.write_files(folder, chains, summary, params, options.t_learn_s)
    return ChainResult(summary, None if out is None else Path(out), chains)


def long_chain(options: LongChainOptions | None = None, out=None, *, progress: bool = False,
               command: str | None = None) -> ChainResult:
    """Long chains without an expert (thesis §6.2): ``chain`` with LongChainOptions."""
    options = LongChainOptions() if options is None else options
    return chain(options, out, progress=progress, command=command)


def emergence(options: EmergenceOptions | None = None, out=None, *, progress: bool = False,
              command: str | None = None) -> EmergenceResult:
    """Behaviour emergence (thesis §6.1): when each pair of naive learners discovered dancing; the summary has the
    first, median and last discovery times and the directions (docs/files.md)."""
    options = EmergenceOptions() if options is None else options
    from . import emergence as found_by
    from .executors import executor

    params = options.brain_params()
    config = pair_config(options, options.t_learn_s)
    seeds = [options.seed + i for i in range(options.runs)]
    runs = []
    with _run_folder(options, out, command) as folder:
        with executor(options.workers, options.dask) as (pool, chunks), \
                _progress(progress, round(options.t_learn_s / 0.1), f"emergence x{options.runs}") as update:
            found = found_by.run_emergence(seeds, config, params, options.threshold, progress=update, pool=pool,
                                           chunks=chunks, bus=options.bus, keep_runs=runs, rates=options.rates)
        header = {**results.header("emergence", command, found_by.config_of(options, config, params)),
                  "seed": options.seed}
        summary = found_by.summarise(found, header)
        found_by.write_files(folder, summary, found, runs, options.t_learn_s)
    return EmergenceResult(summary, None if out is None else Path(out), found, runs)


def thesis(options: ThesisOptions | None = None, out=None, *, progress: bool = False,
           command: str | None = None) -> ThesisResult:
    """Every experiment of the thesis (chains.thesis.plan), one sub-folder each, and report.md beside the thesis's
    values. ``out`` holding an interrupted programme of the same options continues it: finished sub-experiments are
    kept, an interrupted chain resumes."""
    options = ThesisOptions() if options is None else options
    from . import thesis as programme

    common = {"seed": options.seed, "brain": options.brain_params(), "workers": options.workers,
              "dask": options.dask}
    with _run_folder(options, out, command) as folder:
        earlier = programme._load(folder / "summary.json") or {}
        timings, summaries = {}, {}
        for name, step in programme.plan(options.scale):
            sub = folder / name
            if (sub / "summary.json").exists():          # done in an earlier, interrupted run of this programme
                timings[name] = earlier.get("wall_s", {}).get(name)
                summaries[name] = programme._load(sub / "summary.json")
                continue
            step = dataclasses.replace(step, **{k: v for k, v in common.items() if hasattr(step, k)})
            print(f"[thesis] {name}: {step.experiment} {_described(step)}", flush=True)
            start = time.perf_counter()
            summaries[name] = run(step, sub, command=command).summary
            timings[name] = time.perf_counter() - start
        config_record = {k: v for k, v in experiment_table(options).items() if k != "experiment"}
        summary = {**results.header("thesis", command, config_record), "scale": options.scale, "wall_s": timings,
                   "total_wall_s": sum(t for t in timings.values() if t is not None)}
        programme.write_report(folder, summary)
        results.write_json(folder / "summary.json", summary)            # last: the programme is complete
    return ThesisResult(summary, None if out is None else Path(out), summaries)


def _described(options) -> str:
    """The options of a step that differ from its experiment's defaults, as ``name=value``."""
    defaults = type(options)()
    return " ".join(f"{f.name}={getattr(options, f.name)}" for f in dataclasses.fields(options)
                    if f.name != "brain" and getattr(options, f.name) != getattr(defaults, f.name))


def population(options: PopulationOptions | None = None, out=None, *, progress: bool = False,
               command: str | None = None) -> PopulationResult:
    """A population of agents in one arena (thesis §7.7.2); the summary has the run in numbers (consensus, final
    shares and domains, inheritance), the folder every agent, sample, snapshot and interaction (docs/files.md)."""
    options = PopulationOptions() if options is None else options
    from . import population_summary
    from .population import run_population

    from .population_bus import population_rig

    params = options.brain_params()
    config = options.config()
    if options.lab is not None and options.arena_size is None:      # the lab's own arena
        from firmware_bridge.lab import load_runnable_lab
        config = dataclasses.replace(config, arena_size=load_runnable_lab(options.lab).arena_size_m)
    rig_name = f"--lab {options.lab}" if options.lab else "--bus" if options.bus else "in-process"
    with _run_folder(options, out, command) as folder:
        with population_rig(options.bus, options.lab, config, options.clock_scale or 1.0, options.zenoh_clients) as rig, \
                _progress(progress, round(config.duration_s / 0.1), f"population x{options.agents}") as update:
            pop = run_population(config, options.seed, params, progress=update, rig=rig)
        header = {**results.header("population", command, population_summary.config_record(config, params, rig_name)),
                  "seed": options.seed}
        summary = population_summary.write(pop, folder, params, header, render=options.render)
    if pop.stopped:
        raise IncompleteRun(f"{pop.stopped}; the first {pop.ran_s:g} s are in {out if out is not None else 'the result'} "
                            "(its summary says so in warnings)")
    return PopulationResult(summary, None if out is None else Path(out), pop)


FUNCTIONS = {"vat": vat, "pair": pair, "chain": chain, "long-chain": long_chain, "emergence": emergence,
             "population": population, "thesis": thesis}


def run(options, out=None, *, progress: bool = False, command: str | None = None) -> Result:
    """The experiment ``options`` are for (any of the options classes), as its own function runs it."""
    return FUNCTIONS[options.experiment](options, out, progress=progress, command=command)


def run_file(path, out=None, *, progress: bool = False, command: str | None = None) -> Result:
    """The experiment of an experiment file (``python -m chains run --config FILE``)."""
    return run(read_experiment_file(path), out, progress=progress, command=command)
