"""The import graph points one way (docs/architecture.md, "Layers").

chains -> controller; sim_backend and firmware_bridge implement controller's backend contract and
may import controller, never chains; sim_backend never imports firmware_bridge and firmware_bridge
imports sim_backend only where an emulated robot lives in a simulated world (the emulators) or
where the simulator's IR model is the sensor (the exceptions below, each with its reason). Nothing
imports chains except chains, tests and bench. The brain (controller outside controller.bus) uses
the standard library, numpy, scipy, msgspec and numba only; Zenoh lives in controller.bus.

Every import statement counts, also those inside functions: a lazy import is still a dependency.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("controller", "sim_backend", "firmware_bridge", "chains")
CHECKED = PACKAGES + ("examples",)
BRAIN_THIRD_PARTY = {"numpy", "scipy", "msgspec", "numba"}
BUS_THIRD_PARTY = BRAIN_THIRD_PARTY | {"zenoh"}
MAY_IMPORT = {
    "controller": {"controller"},
    "sim_backend": {"controller", "sim_backend"},
    "firmware_bridge": {"controller", "firmware_bridge"},
    "chains": set(PACKAGES),
    "examples": {"controller", "sim_backend", "firmware_bridge"},
}
EMULATORS = ("firmware_bridge.emulator", "firmware_bridge.emulated_world", "firmware_bridge.can_emulator",
             "firmware_bridge.emulators")
# (importer, imported): named exceptions, each with its reason
CORE_BUS_USERS = {
    ("controller.detections", "controller.bus.messages"): "the tracker's frame shares the bus codec's header check "
                                                          "(pure struct code, no Zenoh: see the subprocess tests)",
}
SIM_IR_USERS = {     # the simulator's IR model standing in for a real sensor
    ("firmware_bridge.perception", "sim_backend.ir"): "tracker perception: tracked poses -> the simulator's IR counts",
    ("firmware_bridge.calibrate", "sim_backend.ir"): "the gap at which the simulated e-puck detects a partner",
    ("firmware_bridge.lab", "sim_backend.ir"): "the reflectance of an emulated robot's shell",
}


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(source: str, module: str, is_package: bool = False) -> set[str]:
    """Every module ``source`` imports (relative imports resolved against ``module``)."""
    found = set()
    package = module.split(".") if is_package else module.split(".")[:-1]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            target = ".".join(base + ([node.module] if node.module else []))
            for alias in node.names:    # from p import m: the module p.m where there is one, else p
                found.add(f"{target}.{alias.name}" if _is_module(f"{target}.{alias.name}") else target)
    return found


def _is_module(name: str) -> bool:
    path = ROOT.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _within(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def violations(module: str, imported: set[str]) -> list[str]:
    """Why each of ``module``'s imports breaks the layers (empty: none does)."""
    layer = module.split(".")[0]
    out = []
    for name in sorted(imported):
        top = name.split(".")[0]
        if top in PACKAGES:
            allowed = top in MAY_IMPORT[layer]
            if layer == "firmware_bridge" and top == "sim_backend":
                allowed = _within(module, EMULATORS) or (module, name) in SIM_IR_USERS
            if (layer == "controller" and not _within(module, ["controller.bus"]) and _within(name, ["controller.bus"])
                    and (module, name) not in CORE_BUS_USERS):
                allowed = False          # the brain does not reach into the bus
            if not allowed:
                out.append(f"{module} imports {name}")
        elif layer == "controller" and top not in sys.stdlib_module_names and top != "__future__":
            permitted = BUS_THIRD_PARTY if _within(module, ["controller.bus"]) else BRAIN_THIRD_PARTY
            if top not in permitted:
                out.append(f"{module} imports {name} (controller uses only {', '.join(sorted(permitted))})")
    return out


def sources():
    for package in CHECKED:
        for path in sorted((ROOT / package).rglob("*.py")):
            yield path


def test_no_module_imports_against_the_layers():
    problems = []
    for path in sources():
        module = module_name(path)
        problems += violations(module, imports(path.read_text(encoding="utf-8"), module, path.name == "__init__.py"))
    assert not problems, "imports against the layers (docs/architecture.md):\n" + "\n".join(problems)


def test_every_layer_has_modules_to_check():
    names = [module_name(p) for p in sources()]
    for package in PACKAGES:
        assert sum(n.split(".")[0] == package for n in names) >= 5, package
    assert "controller.bus.session" in names and "controller.epuck" in names


@pytest.mark.parametrize("module, source, expected", [
    ("sim_backend.overhead_camera", "from firmware_bridge.detections import Detection", "firmware_bridge.detections"),
    ("controller.agent", "import sim_backend", "sim_backend"),
    ("controller.brain", "def f():\n    from chains import pair", "chains"),
    ("controller.agent", "from .bus import session", "controller.bus"),
    ("controller.agent", "from . import bus", "controller.bus"),
    ("controller.detections", "from .bus import session", "controller.bus.session"),
    ("controller.brain", "import zenoh", "zenoh"),
    ("controller.kernels", "import pymunk", "pymunk"),
    ("firmware_bridge.backend", "from sim_backend.world import World", "sim_backend.world"),
    ("firmware_bridge.perception", "from sim_backend.world import World", "sim_backend.world"),
    ("sim_backend.world", "from chains.observer import Observer", "chains.observer"),
    ("examples.bus_client", "import chains.cli", "chains.cli"),
])
def test_the_check_catches_an_upward_import(module, source, expected):
    found = violations(module, imports(source, module))
    assert len(found) == 1 and f"imports {expected}" in found[0], found


@pytest.mark.parametrize("module, source", [
    ("controller.bus.remote", "import zenoh\nfrom ..backend import Backend\nfrom . import messages"),
    ("controller.bus", "from . import topics"),
    ("controller.detections", "from .bus.messages import unpack_header"),
    ("firmware_bridge.emulated_world", "from sim_backend.backend import SimBackend"),
    ("firmware_bridge.emulators.serial", "from sim_backend.backend import SimBackend"),
    ("firmware_bridge.perception", "from sim_backend import ir"),
    ("chains.pair", "from sim_backend.backend import SimBackend\nfrom firmware_bridge.lab import open_lab"),
    ("controller.brain", "import numpy, math, json\nfrom numba import njit"),
])
def test_the_check_allows_the_layers(module, source):
    assert violations(module, imports(source, module, module == "controller.bus")) == []


def loaded_by(imports: str, watched) -> list[str]:
    """Which of ``watched`` a fresh interpreter has loaded after ``import <imports>``."""
    code = f"import sys, {imports}\nprint(' '.join(m for m in {tuple(watched)!r} if m in sys.modules))"
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    return run.stdout.split()


@pytest.mark.parametrize("module", ["controller", "controller.brain", "controller.agent", "controller.behaviours",
                                    "controller.epuck", "controller.detections", "controller.bus.messages"])
def test_the_brain_loads_no_bus_simulator_or_hardware(module):
    assert loaded_by(module, ("zenoh", "pymunk", "firmware_bridge", "sim_backend", "chains")) == []


def test_the_simulator_loads_no_hardware_package():
    assert loaded_by("sim_backend.backend, sim_backend.overhead_camera", ("zenoh", "firmware_bridge", "chains")) == []


def test_loaded_by_sees_what_an_import_loads():
    assert loaded_by("controller.bus.session", ("zenoh", "pymunk")) == ["zenoh"]


ROBOT_NUMBERS = {0.0355, 0.0205, 0.053, -17.2, -45.9, -151.5, 151.2, 45.8, 17.1}   # controller/epuck.py


def test_the_robot_is_stated_once():
    """The e-puck's dimensions and sensor headings appear as literals only in controller/epuck.py."""
    copies = []
    for path in sources():
        if path == ROOT / "controller" / "epuck.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            value = node.value if isinstance(node, ast.Constant) else None
            if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub) and isinstance(node.operand, ast.Constant):
                value = -node.operand.value if isinstance(node.operand.value, float) else None
            if isinstance(value, float) and value in ROBOT_NUMBERS:
                copies.append(f"{path.relative_to(ROOT)}:{node.lineno}: {value}")
    assert not copies, "the e-puck's numbers belong in controller/epuck.py:\n" + "\n".join(copies)
