"""Checkpoint and resume: a chain run killed mid-way (SIGKILL) continues to exactly the uninterrupted result."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from chains.cli import main
from controller import state_io
from controller.state import StateError

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["run", "chain", "--runs", "2", "--generations", "6", "--t-learn", "2m", "--seed", "7", "--no-progress"]


def checkpoint_generation(out: Path):
    try:
        return state_io.load(out / "checkpoint.npz")[3]["generation"]
    except (FileNotFoundError, StateError):
        return None


def test_killed_chain_run_resumes_to_the_uninterrupted_result(tmp_path):
    whole, broken = tmp_path / "whole", tmp_path / "broken"
    assert main(ARGS + ["--out", str(whole)]) == 0

    proc = subprocess.Popen([sys.executable, "-m", "chains", *ARGS, "--out", str(broken)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            g = checkpoint_generation(broken)
            if g is not None and 1 <= g < 5:
                os.kill(proc.pid, signal.SIGKILL)
                break
            if proc.poll() is not None:
                pytest.fail("the run ended before it could be interrupted")
            time.sleep(0.01)
        else:
            pytest.fail("no checkpoint appeared")
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (broken / "summary.json").exists()          # it really was cut off

    assert main(["resume", str(broken), "--no-progress"]) == 0
    a = json.loads((whole / "summary.json").read_text())
    b = json.loads((broken / "summary.json").read_text())
    assert a["chains"] == b["chains"] and a["fail_rate_by_generation"] == b["fail_rate_by_generation"]
    for name in ("agents.csv",):
        assert (whole / name).read_bytes() == (broken / name).read_bytes()
    for seed in (7, 8):
        assert (whole / "states" / f"chain{seed}.npz").exists() and (broken / "states" / f"chain{seed}.npz").exists()


def test_resume_refuses_a_directory_without_a_run(tmp_path):
    with pytest.raises(SystemExit, match="nothing to resume"):
        main(["resume", str(tmp_path)])


def test_a_different_run_into_the_same_directory_is_refused(tmp_path):
    args = ["run", "chain", "--runs", "1", "--generations", "2", "--t-learn", "30s", "--no-progress"]
    assert main(args + ["--out", str(tmp_path)]) == 0
    with pytest.raises(SystemExit, match="holds a different run"):
        main(["run", "chain", "--runs", "2", "--generations", "2", "--t-learn", "30s", "--no-progress",
              "--out", str(tmp_path)])
