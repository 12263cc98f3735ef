"""Every experiment's summary.json matches its JSON Schema (chains/schemas, docs/files.md), the schemas are strict
enough to reject a broken summary, and docs/files.md names every summary field and every CSV column."""
import copy
import csv
import json
import re
from pathlib import Path

import pytest

from chains import schemas, thesis
from chains.experiments import ChainOptions, EmergenceOptions, LongChainOptions, PairOptions
from chains.cli import main

DOCS = Path(__file__).resolve().parents[1] / "docs" / "files.md"
SCHEMA_DIR = Path(schemas.__file__).parent


def tiny_thesis(scale):
    """The thesis programme's shape (a pair sweep, chains, emergence, a long chain) at sizes of seconds."""
    return [("pairs", PairOptions(runs=2, t_learn_s=(15.0, 30.0), render=False)),
            ("chain_1m", ChainOptions(runs=2, generations=3, t_learn_s=30.0)),
            ("emergence", EmergenceOptions(runs=2, t_learn_s=150.0)),
            ("long_chain_12m", LongChainOptions(runs=1, generations=3, t_learn_s=30.0))]


RUNS = {
    "vat": ["run", "vat", "--runs", "2", "--minutes", "1.5", "--rewarded", "both"],
    "pair": ["run", "pair", "--runs", "2", "--t-learn", "30s", "--no-render"],     # renderings: 20 s more
    "chain": ["run", "chain", "--runs", "1", "--generations", "3", "--t-learn", "30s", "--no-expert"],
    "diagnose emergence": ["diagnose", "emergence", "--runs", "2", "--t-learn", "150s"],
    "population": ["run", "population", "--agents", "4", "--hours", "0.02", "--lifetime", "40s", "--sample", "10s"],
    "thesis": ["run", "thesis"],
}


@pytest.fixture(scope="module")
def run_folders(tmp_path_factory):
    """Each experiment run once on tiny settings in this process; {name: its --out folder}."""
    root = tmp_path_factory.mktemp("summaries")
    folders = {}
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(thesis, "plan", tiny_thesis)
        patch.setattr(thesis, "CHAIN_TIMES", ["1m"])
        for name, argv in RUNS.items():
            folders[name] = root / name.replace(" ", "_")
            assert main([*argv, "--out", str(folders[name]), "--no-progress"]) == 0
    return folders


def summaries(folders) -> dict:
    """Every summary.json below the run folders, by its path relative to their root."""
    root = next(iter(folders.values())).parent
    return {p.relative_to(root).as_posix(): json.loads(p.read_text()) for p in sorted(root.rglob("summary.json"))}


def test_every_summary_of_every_experiment_matches_its_schema(run_folders):
    found = summaries(run_folders)
    kinds = {(s["experiment"], "conditions" in s) for s in found.values()}
    assert kinds == {("vat", False), ("pair", False), ("pair", True), ("chain", False), ("long-chain", False),
                     ("emergence", False), ("diagnose emergence", False), ("population", False), ("thesis", False)}
    for path, summary in found.items():
        try:
            schemas.validate(summary)
        except schemas.SummaryError as exc:
            pytest.fail(f"{path}: {exc}")


def _brains(summary):
    """The brain configuration a summary records, if it records one (a sweep's is in its conditions' folders)."""
    brain = summary.get("config", {}).get("brain")
    return [] if brain is None else [brain]


def test_every_experiment_records_the_one_brain(run_folders):
    """One model (issue 13): the vat, pairs, chains, long chains, emergence and populations run on one brain."""
    found = summaries(run_folders)
    recorded = {(s["experiment"], json.dumps(b, sort_keys=True)) for s in found.values() for b in _brains(s)}
    experiments = {e for e, _ in recorded}
    assert {"vat", "pair", "chain", "long-chain", "emergence", "diagnose emergence", "population"} <= experiments
    assert len({b for _, b in recorded}) == 1, sorted(recorded)


def _one(found, experiment, sweep=False):
    return copy.deepcopy(next(s for s in found.values() if s["experiment"] == experiment
                              and ("conditions" in s) == sweep))


def _parent(summary, path):
    """(the object holding the last key of ``path``, that key)."""
    *parents, last = path
    for key in parents:
        summary = summary[key]
    return summary, last


def _set(path, value):
    def change(summary):
        target, key = _parent(summary, path)
        target[key] = value
    return change


def _drop(*path):
    def change(summary):
        target, key = _parent(summary, path)
        del target[key]
    return change


BROKEN = [
    ("vat", _set(["unexpected"], 1), "(top level)"),
    ("vat", _drop("aggregate", "runs_fully_learned"), "aggregate"),
    ("vat", _set(["runs", 0, "rates_last_minute", "R"], 1.5), "runs/0/rates_last_minute/R"),
    ("vat", _set(["runs", 0, "final_weights", "bias"], 0.0), "runs/0/final_weights"),
    ("vat", _set(["config", "brain", "tau_new"], 0.1), "config/brain"),
    ("pair", _set(["seed"], "0"), "seed"),
    ("pair", _set(["runs", 0, "expert"], "X"), "runs/0/expert"),
    ("pair", _set(["runs", 0, "responses", 0], "Q"), "runs/0/responses/0"),
    ("pair", _drop("config", "task", "da_reward"), "config/task"),
    ("chain", _set(["chains", 0, "agents", 0, "generation"], 0), "chains/0/agents/0/generation"),
    ("chain", _set(["society_type"], "F"), "society_type"),
    ("chain", _drop("inheritance", "l_rate_categories", "drops"), "inheritance/l_rate_categories"),
    ("long-chain", _set(["config", "action", "walk_change_s"], [1.0]), "config/action/walk_change_s"),
    ("emergence", _set(["files"], ["pairs.csv"]), "files"),
    ("emergence", _set(["pairs", 0, "direction"], "N"), "pairs/0/direction"),
    ("diagnose emergence", _set(["mechanism", "holds"], "yes"), "mechanism/holds"),
    ("diagnose emergence", _set(["connection_delta_per_episode", "dance", "episodes"], -1),
     "connection_delta_per_episode/dance/episodes"),
    ("thesis", _drop("total_wall_s"), "(top level)"),
    ("thesis", _set(["experiment"], "thesis2"), None),
]


@pytest.mark.parametrize("experiment, change, where", BROKEN,
                         ids=[f"{e}-{i}" for i, (e, _, _) in enumerate(BROKEN)])
def test_a_broken_summary_is_rejected_naming_the_field(run_folders, experiment, change, where):
    summary = _one(summaries(run_folders), experiment)
    schemas.validate(summary)
    change(summary)
    with pytest.raises(schemas.SummaryError) as caught:
        schemas.validate(summary)
    if where is not None:
        assert f": {where}: " in str(caught.value)


def test_the_sweep_form_of_a_pair_summary_is_strict_too(run_folders):
    sweep = _one(summaries(run_folders), "pair", sweep=True)
    schemas.validate(sweep)
    sweep["conditions"][0]["runs"] = []          # a condition's runs belong in its own folder's summary
    with pytest.raises(schemas.SummaryError):
        schemas.validate(sweep)


def _walk(node, path=""):
    """(path, schema) of every property below ``node``, paths as docs/files.md writes them: ``a.b``, and
    ``a[].b`` for a field of the objects in array ``a``; the shared definitions each from their own root."""
    if not isinstance(node, dict):
        return
    for name, sub in node.get("properties", {}).items():
        yield f"{path}.{name}".lstrip("."), sub
        yield from _walk(sub, f"{path}.{name}".lstrip("."))
    if isinstance(node.get("items"), dict):
        yield from _walk(node["items"], f"{path}[]")
    for key in ("additionalProperties", "then", "else"):
        yield from _walk(node.get(key), path)
    for sub in node.get("$defs", {}).values():
        yield from _walk(sub)


@pytest.mark.parametrize("file", sorted(p.name for p in SCHEMA_DIR.glob("*.schema.json")))
def test_every_schema_is_draft_2020_12_with_a_description_on_every_property(file):
    from jsonschema import Draft202012Validator

    schema = json.loads((SCHEMA_DIR / file).read_text())
    Draft202012Validator.check_schema(schema)
    undescribed = [path for path, sub in _walk(schema) if not sub.get("description")]
    assert not undescribed, f"{file}: properties without a description: {undescribed}"


def _documented_names() -> set[str]:
    return set(re.findall(r"`([^`\s]+)`", DOCS.read_text()))


def test_docs_files_md_names_every_summary_field():
    documented = _documented_names()
    missing = sorted({path for file in SCHEMA_DIR.glob("*.schema.json")
                      for path, _ in _walk(json.loads(file.read_text()))} - documented)
    assert not missing, f"docs/files.md does not name these summary fields: {missing}"


def test_docs_files_md_names_every_csv_column(run_folders):
    documented = _documented_names()
    weights = "w<from><to>" in documented          # vat's runs.csv: one column per connection of the network
    missing = set()
    for folder in run_folders.values():
        for table in folder.rglob("*.csv"):
            with table.open() as f:
                header = next(csv.reader(f))
            missing |= {f"{table.name}: {c}" for c in header
                        if c not in documented and not (weights and re.fullmatch(r"w\d+", c))}
    assert not missing, f"docs/files.md does not name these CSV columns: {sorted(missing)}"


def test_an_unknown_experiment_has_no_schema_and_says_which_exist():
    with pytest.raises(schemas.SummaryError, match="known: vat, pair"):
        schemas.validate({"experiment": "dance-off"})
    with pytest.raises(KeyError, match="known: vat, pair"):
        schemas.schema("dance-off")
