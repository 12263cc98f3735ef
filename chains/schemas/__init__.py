"""JSON Schemas (draft 2020-12) of the experiments' summary.json files, shipped with the package (docs/files.md).

``schema(experiment)`` is the schema of an experiment's summary as a dict; ``validate(summary)`` checks a
summary against the schema its ``experiment`` field names and raises ``SummaryError`` naming the first
offending field. Validation needs the ``jsonschema`` package (``pip install epuck-transmission[schemas]``).
"""
from __future__ import annotations

import json
from functools import cache
from importlib import resources

SCHEMA_FILES = {"vat": "vat", "pair": "pair", "chain": "chain", "long-chain": "chain", "emergence": "emergence",
                "diagnose emergence": "diagnose-emergence", "population": "population", "thesis": "thesis"}
SHARED = "common"       # definitions every experiment's schema refers to


class SummaryError(ValueError):
    """A summary that does not match its experiment's schema; the message names the field and the rule."""


@cache
def _load(name: str) -> dict:
    return json.loads(resources.files(__package__).joinpath(f"{name}.schema.json").read_text())


def schema(experiment: str) -> dict:
    """The JSON Schema of the summary.json of ``experiment`` (a name of ``SCHEMA_FILES``)."""
    if experiment not in SCHEMA_FILES:
        raise KeyError(f"no summary schema for experiment {experiment!r}; known: {', '.join(SCHEMA_FILES)}")
    return _load(SCHEMA_FILES[experiment])


@cache
def _validator(name: str):
    try:
        from jsonschema import Draft202012Validator
        from referencing import Registry, Resource
    except ImportError:
        raise ModuleNotFoundError("validating a summary needs jsonschema: pip install "
                                  "'epuck-transmission[schemas]'") from None

    shared = _load(SHARED)
    registry = Registry().with_resource(shared["$id"], Resource.from_contents(shared))
    checked = _load(name)
    Draft202012Validator.check_schema(checked)
    return Draft202012Validator(checked, registry=registry)


def validate(summary: dict, experiment: str | None = None) -> None:
    """Raise ``SummaryError`` unless ``summary`` matches the schema of ``experiment`` (default: its own
    ``experiment`` field)."""
    experiment = experiment if experiment is not None else (summary.get("experiment")
                                                            if isinstance(summary, dict) else None)
    if experiment not in SCHEMA_FILES:
        raise SummaryError(f"experiment {experiment!r}: no summary schema; known: {', '.join(SCHEMA_FILES)}")
    validator = _validator(SCHEMA_FILES[experiment])
    from jsonschema.exceptions import best_match

    error = best_match(validator.iter_errors(summary))
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "(top level)"
        raise SummaryError(f"{experiment} summary: {where}: {error.message}")
