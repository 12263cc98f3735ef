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
import math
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
MAX_BYTES = 64 * 1024 * 1024  # refuse absurd payloads before unpacking them, packed or unpacked
MAX_MANIFEST_BYTES = 1024 * 1024
NPY_HEADER_BYTES = 4096       # room for a member's .npy header (numpy writes 128 bytes for these arrays)
# members are read only if stored or deflated: zipfile inflates deflate in bounded steps and stops at
# the declared size, but decompresses a bzip2 or LZMA chunk whole before cutting it (a bomb's way in)
_COMPRESSIONS = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)
# Written byte-reproducibly: the same state gives the same bytes on any machine, at any time. Members are
# stored uncompressed (deflate's output depends on the zlib build: zlib-ng and zlib differ), in a fixed
# order (manifest first, then ARRAY_SPECS' order), with a fixed timestamp (the ZIP epoch), host system
# (Unix) and permissions (0644); zipfile would otherwise stamp each member with the local time.
ZIP_DATE_TIME = (1980, 1, 1, 0, 0, 0)
_MEMBER_MODE = 0o100644 << 16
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
    arrays = state.arrays()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        _write_member(zf, "manifest.json", json.dumps(manifest, indent=1, sort_keys=True).encode())
        for name in ARRAY_SPECS:
            member = io.BytesIO()
            little = arrays[name].astype(arrays[name].dtype.newbyteorder("<"), copy=False)   # on any host
            np.lib.format.write_array(member, np.ascontiguousarray(little), allow_pickle=False)
            _write_member(zf, f"{name}.npy", member.getvalue())
    return buf.getvalue()


def _write_member(zf: zipfile.ZipFile, name: str, data: bytes) -> None:
    info = zipfile.ZipInfo(name, date_time=ZIP_DATE_TIME)
    info.compress_type, info.create_system, info.external_attr = zipfile.ZIP_STORED, 3, _MEMBER_MODE
    zf.writestr(info, data)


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
        _check_declared_sizes(zf.infolist(), fail)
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
        _check_array_sizes(zf, manifest, fail)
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


def _check_declared_sizes(infos, fail) -> None:
    """Before anything is decompressed: what the members declare they unpack to must fit the limits."""
    total = sum(info.file_size for info in infos)
    if total > MAX_BYTES:
        raise fail(f"members unpack to {total} bytes, over the {MAX_BYTES}-byte limit (refused unread)")
    for info in infos:
        if info.compress_type not in _COMPRESSIONS:
            raise fail(f"member {info.filename} uses compression method {info.compress_type}; "
                       "only stored (0) and deflate (8) are read")
        if info.filename == "manifest.json" and info.file_size > MAX_MANIFEST_BYTES:
            raise fail(f"manifest.json unpacks to {info.file_size} bytes, over the {MAX_MANIFEST_BYTES}-byte "
                       "limit (refused unread)")


def _check_array_sizes(zf: zipfile.ZipFile, manifest: dict, fail) -> None:
    """Each array member may unpack to no more than the manifest's n_agents and n_nodes imply."""
    n_agents, n_nodes = manifest.get("n_agents"), manifest.get("n_nodes")
    if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in (n_agents, n_nodes)):
        raise fail(f"manifest n_agents and n_nodes must be integers >= 1, got {n_agents!r} and {n_nodes!r}")
    for name, (dtype, suffix) in ARRAY_SPECS.items():
        try:
            info = zf.getinfo(f"{name}.npy")
        except KeyError:
            continue                  # reported as missing when read
        cells = n_agents * math.prod(n_nodes if dim == "N" else dim for dim in suffix)
        allowed = cells * np.dtype(dtype).itemsize + NPY_HEADER_BYTES
        if info.file_size > allowed:
            raise fail(f"array {name}.npy declares {info.file_size} bytes unpacked; {n_agents} agent(s) of "
                       f"{n_nodes} nodes need at most {allowed} (refused unread)")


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
