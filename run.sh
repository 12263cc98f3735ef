#!/usr/bin/env bash
# One entry point for a fresh machine: creates .venv (if needed), installs the
# toolkit into it, then runs the demo or the test suite.
#   bash run.sh demo   -> vat learning test and a learner-expert pair experiment into results/demo/
#   bash run.sh test   -> the whole test suite
set -euo pipefail
cd "$(dirname "$0")"
VENV="${VENV:-.venv}"
PY="${PYTHON:-python3}"
if [[ ! -x "$VENV/bin/python" ]]; then
  "$PY" -m venv "$VENV"
fi
stamp="$VENV/.installed-$(sha1sum pyproject.toml | cut -c1-12)"
if [[ ! -f "$stamp" ]]; then
  "$VENV/bin/python" -m pip install --quiet --upgrade pip
  "$VENV/bin/python" -m pip install --quiet -e ".[test]"
  touch "$stamp"
fi
case "${1:-}" in
  demo)
    shift
    # the demo's own folders: run again, it replaces them (every other run refuses a folder holding a result)
    if [[ -e results/demo/vat || -e results/demo/pair ]]; then
      echo "replacing the previous demo in results/demo/" >&2
      rm -rf results/demo/vat results/demo/pair
    fi
    "$VENV/bin/python" -m chains run vat --runs 10 --seed 0 --out results/demo/vat "$@"
    exec "$VENV/bin/python" -m chains run pair --runs 10 --t-learn 12m --seed 0 --out results/demo/pair "$@"
    ;;
  test)
    shift
    # Tests against the wall clock (marker "realtime": the emulated lab, watchdogs, node faults) run after
    # the parallel suite, one at a time, so that no other test competes with them for the two cores.
    rc=0
    "$VENV/bin/python" -m pytest -n 2 -m "not realtime" "$@" || rc=$?
    "$VENV/bin/python" -m pytest -m realtime "$@" || { r=$?; [[ $r -eq 5 ]] || rc=$r; }
    [[ $rc -eq 5 ]] && rc=0    # a selection with no test in one of the two phases is not a failure
    exit $rc
    ;;
  *)
    echo "usage: bash run.sh demo|test [extra arguments]" >&2
    exit 2
    ;;
esac
