"""The neural-state file format (version 1), documented in docs/state-format.md.

A state file is a ZIP archive (conventionally ``.npz``) holding
``manifest.json`` and one ``<name>.npy`` per array of NeuralState, written with
numpy's .npy format and read with ``allow_pickle=False``. The same bytes are
the payload of a brain get/set over the bus. Reading validates everything
(format, version, manifest, arrays, bounds) before anything is returned.
"""
from __future__ import annotations

import io
import json
import os
import tempfile
import tokenize
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .network import Network
from .params import BrainParams
from .state import ARRAY_SPECS, NeuralState, StateError, validate

FORMAT_NAME = "epuck-ctrnn-neural-state"
FORMAT_VERSION = 1
MAX_BYTES = 64 * 1024 * 1024  # refuse absurd payloads before unpacking them
# What zipfile and numpy raise on corrupt input (found by tests/test_fuzz_parsers.py): corrupt deflate
# data is a zlib.error, an unknown zip or compression version NotImplementedError, an encrypted member
# RuntimeError; a corrupt .npy header reaches numpy's header parser as SyntaxError or TokenError.
_UNREADABLE = (zipfile.BadZipFile, zlib.error, NotImplementedError, RuntimeError, ValueError, OSError, EOFError,
               SyntaxError, tokenize.TokenError)


def to_bytes(state: NeuralState, network: Network, params: BrainParams, meta: dict | None = None) -> bytes:
    validate(state, network, params)
    manifest = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "n_agents": state.n_agents,
        "n_nodes": network.n_nodes,
        "network": network.to_dict(),
        "params": params.to_dict(),
        "arrays": {k: {"dtype": str(v.dtype), "shape": list(v.shape)} for k, v in state.arrays().items()},
        "meta": meta or {},
    }
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("manifest.json", json.dumps(manifest, indent=1, sort_keys=True))
        for name, value in state.arrays().items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(value), allow_pickle=False)
            zf.writestr(f"{name}.npy", member.getvalue())
    return buf.getvalue()


def from_bytes(data: bytes, source: str = "<bytes>") -> tuple[NeuralState, Network, BrainParams, dict]:
    """Parse and validate a state payload; raise StateError naming ``source``."""
    def fail(why: str) -> StateError:
        return StateError(f"{source}: {why}")

    if len(data) > MAX_BYTES:
        raise fail(f"payload of {len(data)} bytes exceeds the {MAX_BYTES}-byte limit")
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
        names = set(zf.namelist())
    except _UNREADABLE as exc:
        raise fail(f"not a neural-state archive (truncated or corrupt: {exc})") from None
    with zf:
        try:
            manifest = json.loads(zf.read("manifest.json"))
        except KeyError:
            raise fail("manifest.json is missing") from None
        except _UNREADABLE as exc:
            raise fail(f"manifest.json unreadable: {exc}") from None
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_NAME:
            raise fail(f"format is {manifest.get('format') if isinstance(manifest, dict) else None!r}, expected {FORMAT_NAME!r}")
        if manifest.get("version") != FORMAT_VERSION:
            raise fail(f"format version {manifest.get('version')!r} is not supported (this toolkit reads version {FORMAT_VERSION})")
        try:
            network = Network.from_dict(manifest["network"])
            params = BrainParams.from_dict(manifest["params"])
        except (KeyError, TypeError, ValueError) as exc:
            raise fail(f"manifest network/params invalid: {exc}") from None
        arrays = {}
        for name in ARRAY_SPECS:
            member = f"{name}.npy"
            if member not in names:
                raise fail(f"array {member} is missing")
            try:
                arrays[name] = np.lib.format.read_array(io.BytesIO(zf.read(member)), allow_pickle=False)
            except _UNREADABLE as exc:
                raise fail(f"array {member} unreadable: {exc}") from None
    state = NeuralState(**arrays)
    try:
        validate(state, network, params)
    except StateError as exc:
        raise fail(str(exc)) from None
    if manifest.get("n_agents") != state.n_agents or manifest.get("n_nodes") != network.n_nodes:
        raise fail("manifest n_agents/n_nodes disagree with the arrays")
    meta = manifest.get("meta", {})
    if not isinstance(meta, dict):
        raise fail(f"manifest meta must be a JSON object, got {type(meta).__name__}")
    return state, network, params, meta


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write to a temporary file beside ``path`` and rename: never half-written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save(path, state: NeuralState, network: Network, params: BrainParams, meta: dict | None = None) -> None:
    atomic_write_bytes(path, to_bytes(state, network, params, meta))


def load(path) -> tuple[NeuralState, Network, BrainParams, dict]:
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise StateError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return from_bytes(data, source=str(path))
