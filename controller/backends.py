"""Backends by name, imported only when asked for (heavy or optional deps stay unloaded)."""
from __future__ import annotations

import importlib
from importlib.metadata import entry_points

from .backend import Backend

ENTRY_POINT_GROUP = "epuck_transmission.backends"

#: name -> "module:Class"
BACKENDS: dict[str, str] = {
    "sim": "sim_backend.backend:SimBackend",
    "epuck1": "firmware_bridge.backend:HardwareBackend",
    "epuck2": "firmware_bridge.backend:Epuck2Backend",
    "epuck2-can": "firmware_bridge.can_transport:CanEpuck2Backend",
}


def _all() -> dict[str, str]:
    found = dict(BACKENDS)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep.value)
    return found


def available() -> list[str]:
    return sorted(_all())


def backend_class(name: str) -> type[Backend]:
    table = _all()
    if name not in table:
        raise ValueError(f"unknown backend {name!r}; available: {', '.join(sorted(table))}")
    module_name, _, class_name = table[name].partition(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    if not (isinstance(cls, type) and issubclass(cls, Backend)):
        raise TypeError(f"backend {name!r} ({table[name]}) is not a controller.backend.Backend")
    return cls


def create(name: str, **kwargs) -> Backend:
    return backend_class(name)(**kwargs)
