"""What the command line promises (README, "What the toolkit promises about your results"): every flag value
is checked for its type and range with the flag named in a one-line error, never a traceback; a number
computed from too few responses says so; the exact tests hold for large n."""
import contextlib
import io
import json
import math
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from chains import durations, thesis
from chains.experiments import ChainOptions, PairOptions
from chains.cli import main
from chains.stats import binomial_p, sign_test, wilson_interval
from controller.params import BrainParams


def run_cli(argv):
    """(exit code, stdout, stderr) of the command line run in this process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as stop:
            code = stop.code
            if isinstance(code, str):            # SystemExit("error: ...") prints its message and exits 1
                print(code, file=err)
                code = 1
    return code, out.getvalue(), err.getvalue()


def error_line(err: str) -> str:
    """The one line an error gives (argparse prints the usage above it)."""
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1, err
    return lines[0]


BAD_FLAGS = [
    ("pair", ["--set", "inhibitory_plasticity=maybe"], "--set", "boolean"),
    ("pair", ["--set", "w_max=inf"], "--set", "finite"),
    ("pair", ["--set", "w_max=nan"], "--set", "finite"),
    ("pair", ["--set", "tau_c=-1"], "--set", "tau_c must be > 0"),
    ("pair", ["--set", "steps_per_tick=1.5"], "--set", "expected an int"),
    ("pair", ["--set", "w_max"], "--set", "NAME=VALUE"),
    ("vat", ["--set", "snr_db=1e308"], "--set", "-300..300 dB"),
    ("vat", ["--set", "tau=1e-300"], "--set", "h <= tau"),
    ("chain", ["--set", "steps_per_tick=20"], "--set", "0.1 s"),
    ("thesis", ["--scale", "0"], "--scale", "> 0"),
    ("thesis", ["--scale", "nan"], "--scale", "finite"),
    ("emergence", ["--threshold", "-1"], "--threshold", "between 0 and 1"),
    ("emergence", ["--threshold", "2"], "--threshold", "between 0 and 1"),
    ("emergence", ["--threshold", "1"], "--threshold", "between 0 and 1"),
    ("pair", ["--clock-scale", "2"], "--clock-scale", "needs --lab"),
    ("chain", ["--clock-scale", "2"], "--clock-scale", "needs --lab"),
    ("pair", ["--lab", "hw_configs/emulated_lab/lab.toml", "--clock-scale", "0"], "--clock-scale", "> 0"),
    ("pair", ["--bus", "--lab", "hw_configs/emulated_lab/lab.toml"], "--bus and --lab", "exclude"),
    ("pair", ["--da-reward", "inf"], "--da-reward", "finite"),
    ("chain", ["--da-punish", "nan"], "--da-punish", "finite"),
    ("vat", ["--minutes", "inf"], "--minutes", "finite"),
    ("vat", ["--minutes", "0.5"], "--minutes", "at least 1"),
    ("pair", ["--t-learn", "inf"], "--t-learn", "finite"),
    ("pair", ["--t-learn", "0.05s"], "--t-learn", "0.1 s"),
    ("pair", ["--t-learn", ","], "--t-learn", "at least one"),
    ("pair", ["--t-learn", "1m,60s"], "--t-learn", "twice"),
    ("chain", ["--t-reset", "0"], "--t-reset", "positive"),
    ("pair", ["--seed", str(2 ** 64 + 1)], "--seed", "at most"),
    ("pair", ["--seed", "-1"], "--seed", ">= 0"),
    ("chain", ["--seed", str(2 ** 62)], "--seed", "beyond 2^63"),
    ("thesis", ["--seed", str(2 ** 63 - 1)], "--seed", "beyond 2^63"),
    ("pair", ["--runs", "0"], "--runs", ">= 1"),
    ("pair", ["--runs", "two"], "--runs", "not an integer"),
    ("pair", ["--runs", "100001"], "--runs", "at most 100000"),
    ("thesis", ["--scale", "1e6"], "--scale", "at most 1000"),
    ("chain", ["--generations", "1"], "--generations", ">= 2"),
]


@pytest.mark.parametrize("experiment, flags, flag, words", BAD_FLAGS)
def test_a_bad_flag_value_is_one_line_naming_the_flag_and_writes_nothing(tmp_path, experiment, flags, flag, words):
    out = tmp_path / "out"
    code, _, err = run_cli(["run", experiment, "--out", str(out), "--no-progress", *flags])
    line = error_line(err)
    assert code == 2 and flag in line and words in line, line
    assert not out.exists()


def test_an_empty_out_is_refused(tmp_path):
    code, _, err = run_cli(["run", "pair", "--out", ""])
    assert code == 2 and "--out" in error_line(err)


def test_booleans_take_true_and_false_spellings_only():
    from chains.flag_types import parse_assignments

    assert parse_assignments(["inhibitory_plasticity=False"]).inhibitory_plasticity is False
    assert parse_assignments(["inhibitory_plasticity=true"]).inhibitory_plasticity is True
    assert parse_assignments(["snr_db=inf"]).snr_db == math.inf        # documented: noise off
    with pytest.raises(ValueError, match="boolean"):
        parse_assignments(["inhibitory_plasticity=maybe"])


def test_a_final_success_from_too_few_responses_says_so(tmp_path):
    code, out, _ = run_cli(["run", "pair", "--runs", "2", "--t-learn", "5s", "--no-render", "--no-progress",
                            "--out", str(tmp_path / "short")])
    summary = json.loads((tmp_path / "short" / "summary.json").read_text())
    assert code == 0 and summary["warnings"] and "fewer than 10 responses" in summary["warnings"][0]
    assert "warning: final success of 2 of 2" in out
    code, out, _ = run_cli(["run", "pair", "--runs", "2", "--t-learn", "3m", "--no-render", "--no-progress",
                            "--out", str(tmp_path / "long")])
    assert code == 0 and json.loads((tmp_path / "long" / "summary.json").read_text())["warnings"] == []
    assert "warning" not in out


def test_a_chain_rate_from_too_few_responses_says_so(tmp_path):
    code, out, _ = run_cli(["run", "chain", "--runs", "1", "--generations", "2", "--t-learn", "3s",
                            "--no-progress", "--out", str(tmp_path / "c")])
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert code == 0 and "rates of R, L and N of 1 of 1" in summary["warnings"][0] and "warning:" in out
    assert summary["chains"][0]["agents"][0]["n_responses"] < 10


def test_a_sweep_with_a_condition_without_responses_still_draws_and_reports(tmp_path):
    code, out, err = run_cli(["run", "pair", "--runs", "1", "--t-learn", "0.1s,0.2s", "--no-progress", "--no-render",
                              "--out", str(tmp_path / "s")])
    assert code == 0 and "Traceback" not in err and "n/a" in out
    assert (tmp_path / "s" / "success_vs_t_learn.png").exists()


def test_the_exact_tests_come_from_scipy_and_hold_beyond_a_thousand():
    from scipy.stats import binomtest

    assert binomial_p(700, 2000, 0.3) == pytest.approx(binomtest(700, 2000, 0.3).pvalue, rel=1e-12)
    assert 0.0 <= binomial_p(5000, 10_000, 0.5) <= 1.0 and math.isfinite(sign_test(3000, 2000))
    assert sign_test(3000, 2000) < 1e-40
    lo, hi = wilson_interval(1500, 5000)
    assert lo < 0.3 < hi and hi - lo < 0.03
    assert binomial_p(0, 0, 0.5) == 1.0 and wilson_interval(0, 0) == (0.0, 1.0)


# --- the property: whatever the flag values, a completed run or a one-line error -------------------------

SMALL = 3          # valid values are kept small so that every generated run finishes in well under a second


def small_or_invalid(parse, limit):
    """Text the flag's parser rejects, or a value it accepts that is at most ``limit`` (a run stays tiny)."""
    def keep(text):
        try:
            return parse(text) <= limit
        except Exception:      # noqa: BLE001 - any rejection is fine here: the CLI must report it cleanly
            return True
    junk = st.one_of(st.text(max_size=6), st.sampled_from(["nan", "inf", "-inf", "1e400", "-0", "", " ", "0x10"]))
    numbers = st.one_of(st.integers(-3, math.ceil(limit) + 2).map(str), st.floats().map(repr))
    return st.one_of(junk, numbers).filter(keep)


def last_duration(text):
    return max(durations.seconds_list(text))


# flag -> (values that run quickly, parser, the largest value a quick run takes, always given: it sizes the run)
FLAGS = {
    "--runs": (["1", "2"], int, 2, True),
    "--t-learn": (["0.1s", "1s", "2s", "1s,2s"], last_duration, 2, True),
    "--generations": (["2", "3"], int, 3, True),
    "--minutes": (["1", "1.1"], float, 1.2, True),
    "--seed": (["0", "7", str(2 ** 40)], int, 2 ** 65, False),
    "--da-reward": (["1", "0.5", "0"], float, 10, False),
    "--da-punish": (["-0.5", "-1"], float, 10, False),
    "--t-reset": (["1s", "0.5s"], last_duration, 2, False),
    "--repeat-dance": (["0.1s", "1s"], last_duration, 2, False),
    "--threshold": (["0.5", "0.8"], float, 1.5, False),
    "--scale": (["0.1", "1"], float, 2, False),
    "--clock-scale": (["2"], float, 4, False),
    "--workers": (["1"], int, 1, False),
    "--rewarded": (["R", "L", "both"], str, None, False),
    "--expert": (["R", "L", "both"], str, None, False),
    "--initial": (["R", "L", "both"], str, None, False),
}
EXPERIMENTS = {
    "vat": ["--runs", "--minutes", "--seed", "--rewarded"],
    "pair": ["--runs", "--t-learn", "--seed", "--da-reward", "--da-punish", "--t-reset", "--repeat-dance", "--expert",
             "--clock-scale", "--workers"],
    "chain": ["--runs", "--t-learn", "--generations", "--seed", "--da-reward", "--da-punish", "--initial"],
    "long-chain": ["--runs", "--t-learn", "--generations", "--seed", "--da-reward", "--da-punish"],
    "emergence": ["--runs", "--t-learn", "--seed", "--da-reward", "--da-punish", "--threshold", "--t-reset"],
    "thesis": ["--scale", "--seed"],
}
BRAIN = BrainParams().to_dict()
QUICK_BRAIN = {"inhibitory_plasticity": ["true", "false"], "da_shape": ["tick", "impulse"], "w_max": ["5", "20"],
               "tau_c": ["1.5"], "snr_db": ["inf", "20"], "noise_reference": ["fixed"]}


def flag_values(name: str, clean: bool):
    valid, parse, limit, always = FLAGS[name]
    values = st.sampled_from(valid)
    if not clean:
        values = st.one_of(values, st.sampled_from(["x", "R", "?"]) if limit is None else small_or_invalid(parse, limit))
    given_value = values.map(lambda v: [f"{name}={v}"])
    return given_value if always else st.one_of(st.just([]), given_value)


def brain_sets(clean: bool):
    names = st.sampled_from(sorted(QUICK_BRAIN) if clean else [*BRAIN, "nonsense"])
    def value(name):
        quick = st.sampled_from(QUICK_BRAIN.get(name, ["1"]))
        return quick if clean else st.one_of(quick, st.sampled_from(["maybe", "-1", "0", "inf", "nan", "x", "", "2.5"]))
    pairs = names.flatmap(lambda n: value(n).map(lambda v: f"--set={n}={v}"))
    return st.lists(pairs, max_size=2)


def command_lines():
    """``run EXPERIMENT`` with flags whose values all run quickly (clean) or any mix of good and bad values."""
    def build(experiment, clean):
        parts = st.tuples(*[flag_values(f, clean) for f in EXPERIMENTS[experiment]], brain_sets(clean),
                          st.sampled_from([[], ["--no-learning"]] if experiment in ("vat", "pair") else [[]]))
        return parts.map(lambda p: ["run", experiment, *[x for part in p for x in part]])
    return st.tuples(st.sampled_from(sorted(EXPERIMENTS)), st.booleans()).flatmap(lambda e: build(*e))


def tiny_plan(scale):
    return [("pairs", PairOptions(runs=1, t_learn_s=(1.0,), render=False)),
            ("chain_1m", ChainOptions(runs=1, generations=2, t_learn_s=1.0))]


def check_command_line(argv):
    with tempfile.TemporaryDirectory() as tmp, pytest.MonkeyPatch.context() as patch:
        patch.setattr(thesis, "plan", tiny_plan)      # the thesis's own plan runs for hours
        out = Path(tmp) / "out"
        extra = ["--no-render"] if argv[1] == "pair" else []
        code, stdout, err = run_cli([*argv, *extra, "--no-progress", "--out", str(out)])
        assert "Traceback" not in err, err
        event(f"{argv[1]}: exit {code}")
        if code == 0:
            assert (out / "summary.json").exists() and "wrote" in stdout
        else:
            assert code == 2, (code, err)
            error_line(err)
            assert not out.exists() or not any(out.iterdir())


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(argv=command_lines())
def test_every_command_line_is_a_completed_run_or_a_one_line_error(argv):
    check_command_line(argv)


def test_a_duration_too_long_to_count_in_ticks_is_a_usage_error(tmp_path):
    """Found by the property above: a --t-learn near the largest float overflowed counting its ticks."""
    code, _, err = run_cli(["run", "chain", "--runs", "1", "--generations", "2", "--t-learn", "1.797693134862316e+307",
                            "--no-progress", "--out", str(tmp_path / "out")])
    assert code == 2 and "argument --t-learn" in error_line(err) and "too long" in err
