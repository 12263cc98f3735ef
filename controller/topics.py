"""Key expressions of the bus (docs/bus.md): ``epuck/<arena>/<robot>/<topic>`` and liveliness tokens."""
from __future__ import annotations

ROBOT_TOPICS = ("ir", "wheels", "pose", "da", "event", "brain", "control", "status")
ROLES = ("robot", "controller", "observer", "world", "experiment", "tracker")


def robot_prefix(robot_id: str, arena: str | None = None) -> str:
    """``epuck/<arena>/<robot>``; a simulator id such as ``a0/r1`` already names its arena."""
    if not robot_id or robot_id.startswith("/") or robot_id.endswith("/") or "//" in robot_id:
        raise ValueError(f"bad robot id {robot_id!r}")
    if "/" in robot_id:
        return f"epuck/{robot_id}"
    if not arena or "/" in arena:
        raise ValueError(f"robot {robot_id!r} needs an arena name without '/', got {arena!r}")
    return f"epuck/{arena}/{robot_id}"


def arena_of(prefix: str) -> str:
    """The arena of a robot key prefix ``epuck/<arena>/<robot>``."""
    parts = prefix.split("/")
    if len(parts) != 3 or parts[0] != "epuck" or not all(parts):
        raise ValueError(f"bad robot prefix {prefix!r}: expected epuck/<arena>/<robot>")
    return parts[1]


def arenas(prefixes) -> list[list[str]]:
    """Robot prefixes grouped by arena, as many robots per arena as there are, arenas in order of first
    appearance (the observer node's ``arenas``)."""
    groups: dict[str, list[str]] = {}
    for p in prefixes:
        groups.setdefault(arena_of(p), []).append(p)
    return list(groups.values())


def topic(prefix: str, name: str) -> str:
    if name not in ROBOT_TOPICS:
        raise ValueError(f"unknown robot topic {name!r}; known: {', '.join(ROBOT_TOPICS)}")
    return f"{prefix}/{name}"


def alive_key(role: str, name: str) -> str:
    """The liveliness token of a node: ``epuck/alive/<role>/<name>`` (name may contain '/')."""
    if role not in ROLES:
        raise ValueError(f"unknown node role {role!r}; known: {', '.join(ROLES)}")
    return f"epuck/alive/{role}/{name}"
