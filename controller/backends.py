"""Backends by name: the entry points of group ``epuck_transmission.backends``, imported only when asked for.

Ours are declared in pyproject.toml (``[project.entry-points."epuck_transmission.backends"]``); a third
party adds one the same way in its own package (docs/backends.md). Listing never imports a backend, so
a broken third-party entry point costs nothing until it is asked for, and then is a clear error naming
it. Where a third party registers one of our names, ours is the one created.
"""
from __future__ import annotations

from importlib.metadata import EntryPoint, entry_points

from .backend import Backend

ENTRY_POINT_GROUP = "epuck_transmission.backends"
DISTRIBUTION = "epuck-transmission"        # the distribution whose entry points are "ours"


class BackendLoadError(ImportError):
    """A registered backend that cannot be imported or is not a controller.backend.Backend."""


def _distribution(ep: EntryPoint) -> str:
    return ep.dist.name if ep.dist is not None else "?"


def _ours(ep: EntryPoint) -> bool:
    return _distribution(ep).replace("_", "-").lower() == DISTRIBUTION


def _registry() -> dict[str, EntryPoint]:
    found = entry_points(group=ENTRY_POINT_GROUP)
    table = {ep.name: ep for ep in found if not _ours(ep)}
    table.update({ep.name: ep for ep in found if _ours(ep)})
    if not any(_ours(ep) for ep in table.values()):
        raise LookupError(f"no backends of {DISTRIBUTION} are registered (entry point group {ENTRY_POINT_GROUP!r}): "
                          "install the package, e.g. pip install -e .")
    return table


def available() -> list[str]:
    """Every registered backend's name, ours and third parties', without importing any."""
    return sorted(_registry())


def builtin() -> list[str]:
    """Our backends' names (the ones our tests and configs may name)."""
    return sorted(name for name, ep in _registry().items() if _ours(ep))


def backend_class(name: str) -> type[Backend]:
    table = _registry()
    if name not in table:
        raise ValueError(f"unknown backend {name!r}; available: {', '.join(sorted(table))}")
    ep = table[name]
    where = f"backend {name!r} (entry point {ep.value} of {_distribution(ep)})"
    try:
        cls = ep.load()
    except Exception as exc:       # whatever a third party's import raises: name it, do not pass it through bare
        raise BackendLoadError(f"{where} cannot be imported: {type(exc).__name__}: {exc}") from exc
    if not (isinstance(cls, type) and issubclass(cls, Backend)):
        raise BackendLoadError(f"{where} is not a controller.backend.Backend")
    return cls


def create(name: str, **kwargs) -> Backend:
    """A new backend ``name`` built with ``kwargs`` (e.g. ``create("sim", n_arenas=4, arena_size=(2, 2),
    arena_seeds=[0, 1, 2, 3])``, ``create("epuck2-can", node_ids=[42, 43])``)."""
    return backend_class(name)(**kwargs)
