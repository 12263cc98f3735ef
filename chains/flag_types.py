"""Values of command-line flags: argparse ``type=`` functions and the checks across flags.

A type function raises ``argparse.ArgumentTypeError``; argparse then prints the usage and
``error: argument --scale: ...``, naming the flag, and exits with status 2. ``check_run_flags``
runs after parsing for what one flag alone cannot tell (``--clock-scale`` needs ``--lab``, the
largest seed a run derives). Every experiment command uses these, so a value is judged the
same way wherever it is given.
"""
from __future__ import annotations

import argparse
import math

from controller.params import BrainParams

MAX_SEED = 2 ** 63 - 1            # seeds become int64 generator keys (controller.rng.new_state)
MAX_RUNS = 100_000                # one batch of runs lives in memory at once: beyond this, split it over --seed
CONTROL_TICK_S = 0.1              # every experiment steps its world and brains in 0.1 s ticks (chains.pair.TICK_S)
MAX_SCALE = 1000.0                # `run thesis --scale`: 1000 x the thesis's 60 naive pairs stays within MAX_RUNS
INFINITE_ALLOWED = ("snr_db",)    # snr_db = inf switches the noise off (docs/model.md); every other float is finite
SNR_DB_RANGE = (-300.0, 300.0)    # finite SNRs beyond overflow 10^(SNR/10) (BrainParams.noise_std)
TRUE_WORDS = ("true", "yes", "on", "1")
FALSE_WORDS = ("false", "no", "off", "0")


def _number(text: str, kind=float):
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None


def finite_float(text: str) -> float:
    value = _number(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number")
    return value


def positive_float(text: str) -> float:
    value = finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be > 0")
    return value


def open_fraction(text: str) -> float:
    """A share strictly between 0 and 1 (a discovery threshold: 0 is always, 1 never exceeded)."""
    value = finite_float(text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must lie strictly between 0 and 1")
    return value


def positive_int(text: str) -> int:
    value = _number(text, int)
    if value < 1:
        raise argparse.ArgumentTypeError("must be >= 1")
    return value


def run_count(text: str) -> int:
    value = positive_int(text)
    if value > MAX_RUNS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_RUNS} (the runs of one command are one batch "
                                         "in memory): split the work over several --seed values")
    return value


def thesis_scale(text: str) -> float:
    value = positive_float(text)
    if value > MAX_SCALE:
        raise argparse.ArgumentTypeError(f"{text!r}: must be at most {MAX_SCALE:g}")
    return value


def non_negative_int(text: str) -> int:
    value = _number(text, int)
    if value < 0:
        raise argparse.ArgumentTypeError("must be >= 0")
    return value


def seed(text: str) -> int:
    value = non_negative_int(text)
    if value > MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be at most 2^63 - 1 = {MAX_SEED}")
    return value


def generation_count(text: str) -> int:
    value = _number(text, int)
    if value < 2:
        raise argparse.ArgumentTypeError("must be >= 2: a chain of N generations is A0 and N - 1 learners")
    return value


def non_empty_path(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a path, got an empty string")
    return text


def boolean(text: str) -> bool:
    word = text.strip().lower()
    if word in TRUE_WORDS:
        return True
    if word in FALSE_WORDS:
        return False
    raise argparse.ArgumentTypeError(f"{text!r} is not a boolean: use true or false")


def brain_value(name: str, raw: str, kind: type):
    """One ``--set NAME=VALUE`` value as the type of that brain parameter."""
    if kind is bool:
        try:
            return boolean(raw)
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"{name}={raw!r}: expected a boolean: true or false") from None
    if kind in (int, float):
        try:
            value = kind(raw)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}={raw!r}: expected {'an int' if kind is int else 'a float'}") from None
        if kind is float and (math.isnan(value) or (math.isinf(value) and name not in INFINITE_ALLOWED)):
            raise argparse.ArgumentTypeError(f"{name}={raw!r}: must be a finite number")
        if name == "snr_db" and math.isfinite(value) and not SNR_DB_RANGE[0] <= value <= SNR_DB_RANGE[1]:
            raise argparse.ArgumentTypeError(f"{name}={raw!r}: must lie in {SNR_DB_RANGE[0]:g}..{SNR_DB_RANGE[1]:g} dB, "
                                             "or be inf (no noise)")
        return value
    return kind(raw)


def assignment(text: str) -> str:
    """A ``--set NAME=VALUE`` of a known brain parameter with a value of its type (kept as text: run.json
    records the command's own words, and ``parse_assignments`` applies them to the experiment's brain)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expects NAME=VALUE, got {text!r}")
    name, raw = text.split("=", 1)
    fields = BrainParams().to_dict()
    if name not in fields:
        raise argparse.ArgumentTypeError(f"{name}: unknown brain parameter; known: {', '.join(fields)}")
    brain_value(name, raw, type(fields[name]))
    return text


def parse_assignments(pairs: list[str], base: BrainParams | None = None) -> BrainParams:
    """`--set tau_c=3 --set da_shape=tick` -> BrainParams (changes to ``base``); ValueError names the problem."""
    base = base or BrainParams()
    fields = base.to_dict()
    changes = {}
    for pair in pairs:
        try:
            assignment(pair)
            name, raw = pair.split("=", 1)
            changes[name] = brain_value(name, raw, type(fields[name]))
        except argparse.ArgumentTypeError as exc:
            raise ValueError(f"--set {exc}") from None
    try:
        params = base.replace(**changes)
    except ValueError as exc:
        raise ValueError(f"--set: {exc}") from None
    problem = brain_problem(params)
    if problem:
        raise ValueError(f"--set: {problem}")
    return params


def brain_problem(params: BrainParams) -> str | None:
    """What makes a valid BrainParams unfit for the experiments (None: nothing)."""
    if abs(params.tick_s - CONTROL_TICK_S) > 1e-9:
        return (f"h x steps_per_tick = {params.tick_s:g} s; it must stay {CONTROL_TICK_S} s, the control tick of "
                "every experiment")
    if params.h > params.tau:
        return (f"h = {params.h:g} s exceeds tau = {params.tau:g} s; the Euler step of Eq. 4.1 then overshoots and "
                "the network diverges: keep h <= tau")
    return None


def largest_seed(run) -> int:
    """The largest generator seed a run derives from its seed and runs (chains.chain.generation_seed,
    chains.pair.agent_layout); ``run``: the parsed flags or the options (chains.experiments) of an experiment."""
    if run.experiment == "thesis":
        from .thesis import plan
        runs = max(options.runs for _, options in plan(run.scale))
        return 2 * ((run.seed + runs - 1) * 1009 + 50) + 1
    if run.experiment == "population":         # chains.population.agent_seed, then the action module's 2 s + 1
        return 2 * (run.seed * 1_000_003 + 1_000_002) + 1
    last = run.seed + run.runs - 1
    if run.experiment in ("chain", "long-chain"):
        return 2 * (last * 1009 + run.generations) + 1
    return 2 * last + 1


def problem_across(run) -> str | None:
    """What is wrong across the settings of one run, whether flags or options (None: nothing)."""
    if getattr(run, "lab", None) is not None:
        if getattr(run, "bus", False):
            return "--bus and --lab exclude each other: --lab runs over the bus of its lab config already"
    elif getattr(run, "clock_scale", None) is not None:
        return "--clock-scale needs --lab (it scales an emulated lab's clock)"
    if run.experiment == "vat" and run.minutes < 1:
        return "argument --minutes: must be at least 1 (rates are measured over the last minute)"
    if largest_seed(run) > MAX_SEED:
        return f"argument --seed: {run.seed} derives generator seeds beyond 2^63 - 1 for this run; use a smaller --seed"
    return None


def check_run_flags(args, base: BrainParams | None = None) -> str | None:
    """What is wrong across the flags of ``run EXPERIMENT`` (None: nothing)."""
    problem = problem_across(args)
    if problem:
        return problem
    try:
        parse_assignments(args.set, base)
    except ValueError as exc:
        return str(exc)
    return None
