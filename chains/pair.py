"""Isolated learner-expert pairs (thesis §4.2): learning time and success rate.

Every run is one arena of a simulated world: an expert (agent0, R or L) and a
learner (agent1) start facing each other, out of sensor range (thesis
Fig. 4.9a), and are put back there every t_reset. The reward observer judges
each interaction from the two robots' poses only and delivers DA to both.
``run_pairs`` runs a batch of them on a rig (chains.rig): in this process all runs
step together as one batch (one simulated world, one brain batch).
"""
from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np

from controller import backends
from controller.backend import Backend
from controller.behaviours import ActionParams
from controller.params import BrainParams

from .inprocess_rig import Delivery, EpisodeRecording, InProcessRig  # noqa: F401  (Delivery, EpisodeRecording: re-exported)
from .observer import TaskParams
from .rig import TICK_S, Finals, Layout, Rig, RunInterrupted, episode_ends, run_episodes

# The one model (docs/model.md, "One model", where the rule that chose it is): the reward server judges a
# dance over a 0.8 s window (its line and heading thresholds scaled from 20 and 10 degrees over 0.6 s) and its
# DA, latched, is delivered every tick until the next judgement or the interaction's end (a crash's -0.5 too,
# until the robots part); the brain is the vat's (controller/params.py defaults).
PAIR_TASK = TaskParams(repeat_dance_s=None, da_latch=True, dance_window_s=0.8, dance_bearing_deg=20.0 * 0.8 / 0.6,
                       dance_heading_deg=10.0 * 0.8 / 0.6)
PAIR_BRAIN = BrainParams()     # the one brain: the same constants in every experiment


@dataclass(frozen=True)
class PairConfig:
    t_learn_s: float = 12 * 60.0
    t_reset_s: float = 15.0
    learning: bool = True
    arena_size: tuple = (2.0, 2.0)       # m; large enough that walls are rarely met within an episode
    start_separation: float = 0.345      # m between the robots' centres at each reset (the one model; gap 27 cm)
    success_window: int = 10             # success = rolling mean of the last 10 responses
    final_window_s: float = 120.0        # final success = mean success over the last 2 minutes
    task: TaskParams = PAIR_TASK
    action: ActionParams = field(default_factory=ActionParams)
    # A probe, off in every experiment (docs/reproduction.md, "Crashes that last"): after a judged crash
    # the pair stalls (wheels at zero) until the episode's reset, as Stage stalls colliding robots, and
    # the crash is punished again every tick for the first crash_stall_s of the stall.
    crash_stall_s: float = 0.0
    # A reading of the reward delivery the thesis allows, off by default (docs/model.md, "Readings of the reward
    # delivery"; in-process only): DA reaches the brains this long after the observer's judgement (the vat's
    # "delayed reward of an actual task", §4.1.3). (DA latched is the observer's: TaskParams.da_latch.)
    da_delay_s: float = 0.0

    def __post_init__(self) -> None:
        if not (self.da_delay_s >= 0 and abs(self.da_delay_s / TICK_S - round(self.da_delay_s / TICK_S)) < 1e-6):
            raise ValueError(f"PairConfig.da_delay_s must be a non-negative multiple of {TICK_S} s, "
                             f"got {self.da_delay_s!r}")


@dataclass
class PairRun:
    seed: int
    expert: str
    responses: list = field(default_factory=list)   # (t_s, episode, letter) of every learner response
    agent0_responses: list = field(default_factory=list)   # the same for agent0 (expert or teacher)
    meetings: list = field(default_factory=list)    # (episode, t_s) of each episode's first observed interaction
    outcomes: list = field(default_factory=list)    # (t_s, episode, "dance" | "crash" | "stall", da)
    episode_success: list = field(default_factory=list)   # (t_end_s, success or None) after each episode
    episode_weights: list = field(default_factory=list)   # weights at each episode end
    agent0_episode_weights: list = field(default_factory=list)   # agent0's, when it has a brain (a teacher)
    final_success: float | None = None
    final_weights: np.ndarray | None = None


def make_world(seeds, config: PairConfig, robots_per_arena: int = 2) -> Backend:
    """The simulated world of a batch of runs: one arena per run, seeded by the run's seed."""
    return backends.create("sim", n_arenas=len(seeds), robots_per_arena=robots_per_arena,
                           arena_size=config.arena_size, arena_seeds=list(seeds))


def start_poses(config: PairConfig) -> tuple[tuple, tuple]:
    w, h = config.arena_size
    half = config.start_separation / 2
    return (w / 2 - half, h / 2, 0.0), (w / 2 + half, h / 2, math.pi)


def success_series(responses, expert, episode_ends, window: int):
    """Rolling success after each episode: share of the last `window` responses equal to the expert's.

    ``expert`` None (no expert in the pair): success is undefined (None).
    """
    if expert is None:
        return [(t_end, None) for t_end in episode_ends]
    out = []
    times = [t for t, _, _ in responses]                 # responses are logged in time order
    for t_end in episode_ends:
        k = bisect_right(times, t_end)
        past = [x for _, _, x in responses[max(0, k - window):k]]
        out.append((t_end, (sum(x == expert for x in past) / len(past)) if past else None))
    return out


def tick_counts(config: PairConfig) -> tuple[int, int]:
    """Ticks of the whole run and of one episode."""
    n_ticks = round(config.t_learn_s / TICK_S)
    reset_every = round(config.t_reset_s / TICK_S)
    if n_ticks < 1 or reset_every < 1 or abs(n_ticks * TICK_S - config.t_learn_s) > 1e-6:
        raise ValueError("t_learn and t_reset must be positive multiples of 0.1 s")
    return n_ticks, reset_every


def finish_runs(runs, ends, config: PairConfig) -> None:
    """Success after each episode and final success (mean over the last final_window_s)."""
    t_end = round(config.t_learn_s / TICK_S) * TICK_S
    for run in runs:
        target = run.expert if run.expert in ("R", "L") else None
        run.episode_success = success_series(run.responses, target, ends, config.success_window)
        tail = [s for t, s in run.episode_success if t > t_end - config.final_window_s and s is not None]
        run.final_success = float(np.mean(tail)) if tail else None


def run_pairs(seeds, experts, config: PairConfig = PairConfig(), brain_params: BrainParams | None = None,
              progress=None, record=(), partners=None, initial_state=None, world=None, rig: Rig | None = None,
              label: str = "") -> tuple[list[PairRun], Finals]:
    """Run every (seed, expert) pair for config.t_learn_s on ``rig`` (default: in this process).

    ``experts`` gives agent0's kind per run: "R"/"L" (a rule-based expert) or "learner" (a teacher
    with a brain, as in transmission chains). ``partners`` gives agent1's kind ("learner" by
    default, or "R"/"L" for expert-expert checks); responses are logged for agent1. Success is
    counted against agent0's direction when it is an expert (None otherwise). ``initial_state``
    (a NeuralState with one row per brain, in robot order) replaces the brains' fresh state.
    In process, ``world`` is any backend with two robots per run, ``place`` and true poses (default:
    a simulator made here) and ``record`` lists (run, episode) to record; ``rig`` is another rig
    (``stack.rig()`` of chains.bus_stack / chains.lab_pairs), ``label`` names the generation switch
    whose outgoing agents a bus rig archives. Returns the runs and the brains' final states.
    """
    layout = Layout.of(seeds, experts, partners)
    rig = rig if rig is not None else InProcessRig(world, record)
    runs = [PairRun(seed=s, expert=k) for s, k in zip(layout.seeds, layout.kinds[::2])]
    try:
        finals = run_episodes(rig, layout, config, PAIR_BRAIN if brain_params is None else brain_params, runs,
                              initial_state, progress, label)
    except RunInterrupted as exc:
        finish_runs(exc.runs, episode_ends(config), config)
        raise
    finish_runs(runs, episode_ends(config), config)
    return runs, finals


def episode_responses(run: PairRun, n_episodes: int) -> list:
    """The learner's first response in each episode (None where it gave none)."""
    first = {}
    for t, ep, x in run.responses:
        first.setdefault(ep, x)
    return [first.get(ep) for ep in range(n_episodes)]
