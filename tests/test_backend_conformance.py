"""Every backend runs the same conformance suite (controller/conformance.py)."""
import pytest

from controller import backends
from controller.conformance import CHECKS

FACTORIES = {
    "sim": lambda: backends.create("sim", n_arenas=2, robots_per_arena=2, seed=3),
    "sim-single": lambda: backends.create("sim", n_arenas=1, robots_per_arena=1, seed=4),
}


@pytest.mark.parametrize("check", CHECKS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("backend", sorted(FACTORIES))
def test_conformance(backend, check):
    check(FACTORIES[backend])


def test_every_registered_backend_has_a_factory_here():
    assert set(backends.available()) <= {name.split("-")[0] for name in FACTORIES}


def test_unknown_backend_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown backend 'nope'; available: sim"):
        backends.create("nope")
