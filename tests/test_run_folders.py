"""Results are never lost or mixed: a folder holding another run is refused before any work, a run is
complete or absent, a chain's checkpoint has one commit point, and interrupted or killed runs leave no
half-written file and no process behind."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from chains import chain_summary, vat
from chains.cli import main
from controller import state_io

ROOT = Path(__file__).resolve().parents[1]
VAT = ["run", "vat", "--runs", "1", "--minutes", "1", "--no-progress"]
PAIR = ["run", "pair", "--runs", "1", "--t-learn", "1s", "--no-render", "--no-progress"]
CHAIN = ["run", "chain", "--runs", "2", "--generations", "3", "--t-learn", "30s", "--seed", "3", "--no-progress"]


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def no_staging_left(parent: Path) -> bool:
    return not [p for p in parent.iterdir() if ".incomplete-" in p.name]


@pytest.mark.parametrize("second", [PAIR, ["run", "emergence", "--runs", "1", "--t-learn", "1s", "--no-progress"],
                                    VAT, CHAIN, ["run", "thesis", "--scale", "0.1", "--no-progress"]])
def test_a_folder_holding_another_run_is_refused_and_left_as_it_was(tmp_path, second):
    out = tmp_path / "out"
    assert main(VAT + ["--out", str(out)]) == 0
    before = snapshot(out)
    with pytest.raises(SystemExit, match=r"already holds the result of `run vat`.*another --out"):
        main(second + ["--out", str(out)])
    assert snapshot(out) == before and no_staging_left(tmp_path)


def test_a_second_sweep_into_the_same_folder_is_refused(tmp_path):
    sweep = ["run", "pair", "--runs", "1", "--t-learn", "1s,2s", "--no-render", "--no-progress", "--out", str(tmp_path / "s")]
    assert main(sweep) == 0
    assert sorted(p.name for p in (tmp_path / "s").iterdir() if p.is_dir()) == ["t_learn_1s", "t_learn_2s"]
    before = snapshot(tmp_path / "s")
    with pytest.raises(SystemExit, match="already holds"):
        main(sweep[:-1] + [str(tmp_path / "s")])
    assert snapshot(tmp_path / "s") == before


def test_an_out_that_cannot_be_a_folder_is_refused_before_any_work(tmp_path, monkeypatch):
    monkeypatch.setattr(vat, "run_vat", lambda *a, **k: pytest.fail("the run started"))
    (tmp_path / "file").write_text("x")
    for out, words in ((tmp_path / "file", "is a file"), (tmp_path / "file" / "sub", "is a file")):
        with pytest.raises(SystemExit, match=words):
            main(VAT + ["--out", str(out)])


def test_a_failed_or_interrupted_run_leaves_nothing_at_out(tmp_path, monkeypatch, capsys):
    def half_written(folder, *rest):
        (Path(folder) / "summary.json").write_text("{")
        raise KeyboardInterrupt

    monkeypatch.setattr(vat, "write_files", half_written)
    assert main(VAT + ["--out", str(tmp_path / "out")]) == 130
    assert "interrupted: nothing was written to" in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and no_staging_left(tmp_path)


def test_an_empty_folder_is_taken_and_the_files_are_all_there(tmp_path):
    (tmp_path / "out").mkdir()
    assert main(PAIR + ["--out", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert set(summary["files"]) <= {p.name for p in (tmp_path / "out").iterdir()}
    assert no_staging_left(tmp_path)


def test_the_chain_checkpoint_is_one_file_and_a_broken_one_is_a_one_line_error(tmp_path):
    out = tmp_path / "c"
    assert main(CHAIN + ["--out", str(out)]) == 0
    whole = json.loads((out / "summary.json").read_text())
    assert (out / "checkpoint.npz").exists() and not (out / "checkpoint.json").exists()
    meta = state_io.load(out / "checkpoint.npz")[3]
    assert meta["generation"] == 2 and len(meta["chains"]) == 2
    data = (out / "checkpoint.npz").read_bytes()
    (out / "checkpoint.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(SystemExit, match=r"checkpoint.npz: unreadable checkpoint .*delete it"):
        main(["resume", str(out), "--no-progress"])
    (out / "checkpoint.npz").write_bytes(data)
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert json.loads((out / "summary.json").read_text())["chains"] == whole["chains"]


def test_resume_without_a_checkpoint_says_it_starts_at_generation_1(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(CHAIN + ["--out", str(out)]) == 0
    whole = json.loads((out / "summary.json").read_text())
    (out / "checkpoint.npz").unlink()
    (out / "summary.json").unlink()
    capsys.readouterr()
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert "no checkpoint (no generation had finished): starting at generation 1" in capsys.readouterr().out
    assert json.loads((out / "summary.json").read_text())["chains"] == whole["chains"]


def test_a_checkpoint_of_the_two_file_format_still_resumes(tmp_path):
    out = tmp_path / "c"
    assert main(CHAIN + ["--out", str(out)]) == 0
    whole = json.loads((out / "summary.json").read_text())
    states, network, params, meta = state_io.load(out / "checkpoint.npz")
    state_io.save(out / "checkpoint_states.npz", states, network, params, meta={"generation": meta["generation"]})
    (out / "checkpoint.json").write_text(json.dumps({"generation": meta["generation"], "chains": meta["chains"]}))
    (out / "checkpoint.npz").unlink()
    assert chain_summary.load_checkpoint(out)[0] == 2
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert json.loads((out / "summary.json").read_text())["chains"] == whole["chains"]


@pytest.mark.parametrize("record", ['{"argv": [], "args": {"exp', "[]", '{"args": {"experiment": "pair"}}'])
def test_a_truncated_or_foreign_run_record_is_a_one_line_error(tmp_path, record):
    (tmp_path / "run.json").write_text(record)
    with pytest.raises(SystemExit, match=r"^error: .*run.json"):
        main(["resume", str(tmp_path), "--no-progress"])


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pids) -> list[int]:
    alive = []
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.append(pid)
    return alive


def _ignores_sigint(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigIgn:")), 16)
    return bool(mask & (1 << (signal.SIGINT - 1)))


def _all_exit(pids, within_s: float = 10.0) -> bool:
    deadline = time.monotonic() + within_s
    while _alive(pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    return _alive(pids) == []


def _start(argv, out: Path):
    """A run in its own session (as a terminal's Ctrl-C reaches a whole process group), once its workers run."""
    # SIGINT at its default: a suite started in the background of a non-interactive shell ignores it, and an
    # ignored signal stays ignored across exec (a Ctrl-C test would then test nothing)
    proc = subprocess.Popen([sys.executable, "-m", "chains", *argv, "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    # two workers and the resource tracker, each past its start-up (it ignores SIGINT from then on)
    while not (len(kids := _children(proc.pid)) >= 3 and all(map(_ignores_sigint, kids))):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the workers did not start"
        time.sleep(0.1)
    time.sleep(0.5)
    return proc, kids


def _stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


@pytest.mark.skipif(not Path("/proc").exists(), reason="reads the process table from /proc")
def test_workers_exit_when_their_run_is_killed(tmp_path):
    proc, kids = _start(["run", "pair", "--runs", "4", "--t-learn", "10m", "--workers", "2", "--no-render",
                         "--no-progress"], tmp_path / "p")
    try:
        assert len(kids) >= 3
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        assert _all_exit(kids)
        assert not (tmp_path / "p").exists()
    finally:
        _stop(proc)
        for pid in _alive(kids):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.skipif(not Path("/proc").exists(), reason="reads the process table from /proc")
@pytest.mark.parametrize("argv, words", [
    (["run", "chain", "--runs", "2", "--generations", "3", "--t-learn", "10m", "--workers", "2", "--no-progress"],
     "continue with `python -m chains resume"),
    (["run", "pair", "--runs", "4", "--t-learn", "10m", "--workers", "2", "--no-render", "--no-progress"],
     "nothing was written to")])
def test_ctrl_c_stops_cleanly_says_where_to_resume_and_leaves_no_half_written_file(tmp_path, argv, words):
    out = tmp_path / "out"
    proc, kids = _start(argv, out)
    try:
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        # 130 as a shell reports it: the command's exit(130), or (seen under heavy load, cause not pinned down)
        # the process ending by SIGINT after it handled the interrupt and printed its one line
        assert proc.returncode in (130, -signal.SIGINT) and words in err and "Traceback" not in err, err
        assert _all_exit(kids)
        assert no_staging_left(tmp_path)
        if out.exists():              # the chain: its run record and experiment file only, no summary without its files
            assert sorted(p.name for p in out.iterdir()) == ["experiment.toml", "run.json"]
    finally:
        _stop(proc)


def test_a_resumable_run_that_fails_before_its_first_step_leaves_no_folder(tmp_path):
    out = tmp_path / "lab"
    with pytest.raises((SystemExit, Exception)):        # the lab config's own error (firmware_bridge.config)
        main(["run", "chain", "--runs", "1", "--generations", "2", "--t-learn", "1s", "--no-progress",
              "--lab", str(tmp_path / "missing.toml"), "--out", str(out)])
    assert not out.exists()


def test_a_record_from_before_experiment_files_resumes_a_flag_it_does_not_know_at_its_default(tmp_path):
    """A run folder of an older version: run.json holds the parsed flags, no experiment.toml; resume takes it, a
    flag added since at its default, and brings the folder up to date."""
    from chains.cli import parse

    out = tmp_path / "c"
    assert main(CHAIN + ["--out", str(out)]) == 0
    whole = json.loads((out / "summary.json").read_text())
    args = vars(parse(CHAIN + ["--out", str(out)]))
    del args["clock_scale"], args["t_reset"]                # flags that older versions did not have
    (out / "run.json").write_text(json.dumps({"argv": [], "command_line": "python -m chains run chain", "args": args}))
    (out / "experiment.toml").unlink()
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert json.loads((out / "summary.json").read_text())["chains"] == whole["chains"]
    assert (out / "experiment.toml").exists()
    assert json.loads((out / "run.json").read_text())["args"]["experiment"] == "chain"


def test_a_run_whose_brain_diverges_is_one_line_and_leaves_no_result(tmp_path, monkeypatch):
    from controller.state import StateError

    def diverged(folder, *rest):
        (Path(folder) / "responses.csv").write_text("seed\n")
        raise StateError("y: contains NaN or infinite values")

    monkeypatch.setattr(vat, "write_files", diverged)
    with pytest.raises(SystemExit, match=r"^error: the run's neural states are invalid .*NaN.*diverge"):
        main(VAT + ["--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists() and no_staging_left(tmp_path)


@pytest.mark.parametrize("module, step, argv, where", [
    (vat, "write_files", VAT, "nothing was written to"),
    (chain_summary, "save_checkpoint", CHAIN, "keeps every finished step; continue with `python -m chains resume")])
def test_a_lab_or_bus_failure_midway_is_one_line_saying_what_is_kept(tmp_path, monkeypatch, module, step, argv, where):
    from chains.lab_pairs import LabError

    def needs_a_hand(folder, *rest):
        (Path(folder) / "checkpoint.npz").write_bytes(b"a finished generation")
        raise LabError("epuck/lab/emu-0 could not drive home to its start pose: it needs a hand")

    monkeypatch.setattr(module, step, needs_a_hand)
    with pytest.raises(SystemExit, match=f"^error: epuck/lab/emu-0 could not drive home.*; .*{where}"):
        main(argv + ["--out", str(tmp_path / "out")])
