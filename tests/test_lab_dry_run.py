"""The emulated lab: the whole hardware path (pty firmware emulators, firmware bridge, bus, simulated
overhead camera, Kalman tracker, observer on tracked poses, homing resets, brain swaps).

Short runs at 1x-2x real time, after the parallel suite, one at a time (marker realtime; a loaded
machine is no place for 5x); the 10-run reproduction at 10 minutes is measured outside the suite
(docs/reproduction.md, "Lab dry run").
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("zenoh")
pytestmark = pytest.mark.realtime      # wall-clock runs: run.sh runs them after the parallel suite, alone

from chains.cli import main  # noqa: E402
from chains.lab_pairs import lab_stack  # noqa: E402
from chains.pair import run_pairs  # noqa: E402
from chains.pair import PAIR_TASK, PairConfig  # noqa: E402
from chains.schemas import validate  # noqa: E402
from controller import state_io  # noqa: E402

LAB = Path(__file__).parent.parent / "hw_configs" / "emulated_lab" / "lab.toml"


def test_experts_dance_in_the_dry_run_and_every_episode_starts_from_home():
    """Two R experts: the observer, on tracked poses, rewards their dances and sees no crash.

    At the lab's own pace (1x): at 2x, a stall of the tracker's process of a few tenths of a second
    (seen on this 2-core machine with other work running) leaves the robots blind to each other
    (tracker perception) and the observer on predicted poses just as they meet, and they crash."""
    with lab_stack(LAB, clock_scale=1.0) as stack:
        # the dance judged every tick (not once per interaction, the model's), so its length is counted
        every_tick = dataclasses.replace(PAIR_TASK, repeat_dance_s=0.1)
        runs, finals = run_pairs([0], ["R"], PairConfig(t_learn_s=30.0, task=every_tick), partners=["R"],
                                    rig=stack.rig(log=lambda _: None))
        statuses = [stack.control(p, {"op": "status"}) for p in stack.prefixes]
    assert finals.state is None                                      # experts have no brain
    kinds = [k for _, _, k, _ in runs[0].outcomes]
    # ~120 rewarded ticks in the simulator. At most one crash, the first meeting's: seen in one of three runs in
    # docs/reproduction.md ("Perception between e-pucks") and once in a fresh-clone CI run (2026-12-22), the pair
    # dancing in every meeting after it; its cause is not pinned down (the tracker's first poses are suspected)
    assert kinds.count("dance") >= 50 and kinds.count("crash") <= 1 and kinds[-1] == "dance"
    episodes = {e for _, e, k, _ in runs[0].outcomes}
    assert episodes == {0, 1}                                         # both episodes: home, meet, dance
    for s in statuses:                                                # ~300 ticks of 0.1 s in 30 s of lab time
        assert 270 <= s["ticks"] <= 330 and s["dropped"] == 0, s


def test_bare_epucks_on_their_own_ir_crash_when_they_meet_in_the_dry_run():
    """The same two R experts, perceiving each other with their own IR through clear shells
    (hw_configs/emulated_lab_ir): a partner is seen only when touching, so a meeting is a crash.

    Nearly always: in the in-process simulator 40 such pairs over 10 min met 1,195 times, 2 of them
    a dance (docs/reproduction.md, "Perception between e-pucks"). With the partner reflecting as a
    wall (the tracker's IR) the same pairs dance in every meeting."""
    with lab_stack(LAB.parent.parent / "emulated_lab_ir" / "lab.toml", clock_scale=2.0) as stack:
        runs, _ = run_pairs([0], ["R"], PairConfig(t_learn_s=30.0), partners=["R"], rig=stack.rig(log=lambda _: None))
    kinds = [k for _, _, k, _ in runs[0].outcomes]
    # at least one meeting, a crash, and at most one dance (CI runs saw crash, dance, crash and a lone crash, the
    # second episode without a judged meeting); in simulation partners reflecting as walls never crash
    assert kinds.count("crash") >= 1 and kinds.count("dance") <= 1, kinds


def test_a_three_learner_chain_in_the_dry_run_switches_generations_by_brain_swap(tmp_path):
    out = tmp_path / "chain"
    assert main(["run", "chain", "--runs", "1", "--generations", "4", "--t-learn", "30s", "--initial", "R",
                 "--lab", str(LAB), "--clock-scale", "2", "--no-progress", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    validate(summary)                                                  # the same schema as in simulation
    agents = summary["chains"][0]["agents"]
    assert [a["generation"] for a in agents] == [1, 2, 3]
    assert all(a["rates"]["R"] is not None for a in agents)           # every learner responded
    outgoing = sorted(p.name for p in (out / "outgoing").iterdir())
    assert outgoing == ["before_generation_2_emulated-lab_emu-1.npz",
                        "before_generation_3_emulated-lab_emu-0.npz", "before_generation_3_emulated-lab_emu-1.npz"]
    # generation 2's teacher (on emu-0) is generation 1's learner (read back from emu-1): its state
    # went from one robot's controller to the other's by brain set, and taught for a generation
    gen1 = state_io.load(out / "outgoing" / "before_generation_2_emulated-lab_emu-1.npz")[0]
    teacher2 = state_io.load(out / "outgoing" / "before_generation_3_emulated-lab_emu-0.npz")[0]
    assert 270 <= gen1.ticks[0] <= 330
    assert teacher2.ticks[0] > gen1.ticks[0] + 250
    assert np.all(np.abs(teacher2.w[0]) >= np.abs(gen1.w_init[0]) - 1e-12)
    chain_states = state_io.load(out / "states" / "chain0.npz")[0]
    assert chain_states.n_agents == 3


def test_homing_goes_around_a_robot_in_the_way():
    from chains.lab_pairs import DETOUR_M, _detour

    target = (1.0, 0.0, 0.0)
    assert _detour((0.0, 0.0, 0.0), target, [(0.5, 0.5, 0.0)]) == [target]          # nobody in the way
    waypoint, last = _detour((0.0, 0.0, 0.0), target, [(0.5, 0.02, 0.0)])
    assert last == target
    assert waypoint[0] == pytest.approx(0.5) and waypoint[1] == pytest.approx(0.02 - DETOUR_M)   # the free side
    assert waypoint[2] == pytest.approx(np.arctan2(0.14, 0.5))                      # facing the target
    assert _detour((0.0, 0.0, 0.0), target, [(-0.3, 0.0, 0.0)]) == [target]         # behind it: not in the way
