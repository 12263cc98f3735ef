"""`python -m chains run --config FILE`: every run folder's experiment.toml reruns it with the same results, a bad
experiment file is one line naming the file and the key, and the summary header records what made the run."""
import json
import subprocess
from pathlib import Path

import pytest

from chains import experiments, results
from chains.cli import main
from chains.results import HEADER_FIELDS
from controller.params import BrainParams

TINY = {
    "vat": ["run", "vat", "--runs", "2", "--minutes", "1.5", "--rewarded", "both", "--seed", "4"],
    "pair": ["run", "pair", "--runs", "2", "--t-learn", "20s,30s", "--seed", "2", "--no-render", "--da-punish", "-1",
             "--set", "tau_c=3"],
    "chain": ["run", "chain", "--runs", "1", "--generations", "3", "--t-learn", "30s", "--initial", "L"],
    "long-chain": ["run", "long-chain", "--runs", "1", "--generations", "3", "--t-learn", "20s", "--seed", "5"],
    "emergence": ["run", "emergence", "--runs", "2", "--t-learn", "150s", "--threshold", "0.8", "--seed", "1"],
    "population": ["run", "population", "--agents", "4", "--hours", "0.01", "--lifetime", "20s", "--sample", "5s",
                   "--experts", "R:1", "--spawn", "edge", "--arena-size", "2x1.5", "--no-render"],
}


def folder_contents(folder: Path) -> dict:
    """Every file of a run folder by relative path: summaries without their header fields, data files as bytes
    (figures left out: matplotlib's PNGs are not promised byte-stable)."""
    out = {}
    for path in sorted(folder.rglob("*")):
        rel = path.relative_to(folder).as_posix()
        if path.suffix == ".png" or not path.is_file():
            continue
        if path.name == "summary.json":
            summary = json.loads(path.read_text())
            out[rel] = {k: v for k, v in summary.items() if k not in HEADER_FIELDS}
        elif path.name == "run.json":
            out[rel] = json.loads(path.read_text())["args"]
        else:
            out[rel] = path.read_bytes()
    return out


@pytest.mark.parametrize("experiment", sorted(TINY))
def test_a_run_folder_reproduces_from_its_own_experiment_file(tmp_path, experiment):
    first, again = tmp_path / "first", tmp_path / "again"
    assert main([*TINY[experiment], "--no-progress", "--out", str(first)]) == 0
    assert main(["run", "--config", str(first / "experiment.toml"), "--out", str(again), "--no-progress"]) == 0
    before, after = folder_contents(first), folder_contents(again)
    assert set(before) == set(after)
    assert "experiment.toml" in before and any(name.endswith(".csv") for name in before)
    for name in before:
        assert before[name] == after[name], name
    summary = json.loads((again / "summary.json").read_text())
    assert summary["command"].startswith("python -m chains run --config ")


def test_the_experiment_file_holds_the_flags_as_options(tmp_path):
    out = tmp_path / "p"
    assert main([*TINY["pair"], "--no-progress", "--out", str(out)]) == 0
    options = experiments.read_experiment_file(out / "experiment.toml")
    assert isinstance(options, experiments.PairOptions)
    assert (options.runs, options.seed, options.t_learn_s, options.da_punish, options.render) == (2, 2, (20.0, 30.0),
                                                                                                  -1.0, False)
    assert options.brain == BrainParams(tau_c=3.0)                               # the one brain, --set applied


BAD_FILES = [
    ('experiment = "dance-off"\n', "experiment = 'dance-off': must be one of vat, pair"),
    ('experiment = "vat"\nrunz = 3\n', "unknown key(s) runz for vat"),
    ('experiment = "vat"\nruns = "3"\n', "runs: Expected `int`, got `str`"),
    ('experiment = "vat"\nruns = 0\n', "runs: must be >= 1"),
    ('experiment = "pair"\nt_learn_s = [60.0, 60.0]\n', "t_learn_s: give each duration once"),
    ('experiment = "pair"\nt_reset_s = 0.05\n', "t_reset_s: "),
    ('experiment = "pair"\nbus = true\nlab = "lab.toml"\n', "--bus and --lab exclude each other"),
    ('experiment = "emergence"\nthreshold = 1.5\n', "threshold: '1.5': must lie strictly between 0 and 1"),
    ('experiment = "vat"\n[brain]\ntau_q = 1.0\n', "brain: unknown brain constant(s) tau_q"),
    ('experiment = "vat"\n[brain]\ntau = -1.0\n', "BrainParams.tau must be > 0"),
    ('experiment = "vat"\n[brain]\nh = 0.02\n', "h x steps_per_tick"),
    ('experiment = "vat"\nruns = [\n', "not a TOML file"),
]


@pytest.mark.parametrize("text, words", BAD_FILES, ids=[w.split(":")[0][:30] for _, w in BAD_FILES])
def test_a_bad_experiment_file_is_one_usage_line_naming_the_file_and_key(tmp_path, capsys, text, words):
    file = tmp_path / "bad.toml"
    file.write_text(text)
    with pytest.raises(SystemExit) as exit_:
        main(["run", "--config", str(file), "--out", str(tmp_path / "out")])
    assert exit_.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert error.startswith("python -m chains run: error: --config ") and str(file) in error and words in error, error
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv, words", [
    (["run", "--config", "x.toml"], "--config needs --out DIR"),
    (["run"], "give an experiment"),
    (["run", "--config", "x.toml", "--out", "o", "vat", "--out", "o"], "--config replaces an experiment"),
    (["run", "--config", "missing.toml", "--out", "o"], "missing.toml: cannot read it"),
])
def test_config_and_its_flags_are_checked(tmp_path, capsys, monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2 and words in capsys.readouterr().err


def test_the_header_names_the_toolkit_and_its_revision_or_null(monkeypatch):
    head = results.header("vat", None, {"runs": 1})
    assert list(head) == ["experiment", "toolkit", "command", "config", "versions"]
    assert head["toolkit"]["version"] == results.versions()["epuck-transmission"]
    assert head["toolkit"]["revision"] is None or isinstance(head["toolkit"]["revision"], str)

    def no_git(*args, **kwargs):
        raise FileNotFoundError("git")
    results.revision.cache_clear()
    monkeypatch.setattr(subprocess, "run", no_git)
    monkeypatch.setattr(results, "_direct_url_commit", lambda: None)
    try:
        assert results.revision() is None                       # no git, no PEP 610 record: null, never an error
        monkeypatch.setattr(results, "_direct_url_commit", lambda: "0123abc")
        results.revision.cache_clear()
        assert results.revision() == "0123abc"                  # installed from a repository: its commit
    finally:
        results.revision.cache_clear()


def test_an_interrupted_programme_resumes_keeping_its_finished_steps(tmp_path, monkeypatch):
    """A thesis programme run from Python, its chain step and top summary lost as an interrupt leaves them:
    `resume` keeps the finished pair step as it was and completes the chain from its checkpoint."""
    from chains import thesis

    monkeypatch.setattr(thesis, "plan", lambda scale: [
        ("pairs", experiments.PairOptions(runs=1, t_learn_s=(30.0,), render=False)),
        ("chain_1m", experiments.ChainOptions(runs=1, generations=3, t_learn_s=20.0))])
    monkeypatch.setattr(thesis, "CHAIN_TIMES", ["1m"])
    out = tmp_path / "programme"
    first = experiments.thesis(experiments.ThesisOptions(seed=2), out=out)
    assert set(first.summaries) == {"pairs", "chain_1m"} and first.summary["config"]["seed"] == 2
    pairs, chain = (out / "pairs" / "summary.json").read_bytes(), folder_contents(out / "chain_1m")
    (out / "chain_1m" / "summary.json").unlink()
    (out / "summary.json").unlink()
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert (out / "pairs" / "summary.json").read_bytes() == pairs
    assert folder_contents(out / "chain_1m") == chain
    assert json.loads((out / "summary.json").read_text())["wall_s"]["pairs"] is None     # its time was not kept


@pytest.mark.parametrize("options, words", [
    (dict(runs=0), "runs: must be >= 1"),
    (dict(runs=2.5), "runs: '2.5' is not an integer"),
    (dict(expert="X"), "expert: must be one of R, L, both"),
    (dict(t_learn_s="12m"), "t_learn_s: expected a number"),
    (dict(t_learn_s=(0.05,)), "t_learn_s: '0.05': a duration must be a whole number of 0.1 s control ticks"),
    (dict(da_reward=float("nan")), "da_reward: 'nan': must be a finite number"),
    (dict(brain={"tau": 1.0}), "brain: expected a controller.params.BrainParams"),
    (dict(clock_scale=2.0), "--clock-scale needs --lab"),
])
def test_options_made_in_python_are_checked_as_flags_are(options, words):
    with pytest.raises(ValueError) as caught:
        experiments.PairOptions(**options)
    assert words in str(caught.value)


def test_options_take_whole_numbers_for_seconds_and_one_learning_time_alone():
    options = experiments.PairOptions(t_learn_s=120, t_reset_s=15, da_punish=-1)
    assert options == experiments.PairOptions(t_learn_s=(120.0,), t_reset_s=15.0, da_punish=-1.0)
    assert [type(options.t_learn_s[0]), type(options.t_reset_s), type(options.da_punish)] == [float] * 3
    assert "t_learn_s = [\n    120.0,\n]" in experiments.experiment_file(options).decode()    # as the CLI writes it
