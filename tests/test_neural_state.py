"""Neural-state snapshots and the versioned file format."""
import io
import json
import zipfile

import numpy as np
import pytest

from controller import state_io
from controller.brain import Brain
from controller.params import BrainParams
from controller.state import StateError


def exercised_brain(n=3, ticks=400):
    brain = Brain(seeds=range(10, 10 + n))
    for k in range(ticks):
        da = np.full(n, 1.0 if k % 17 == 0 else 0.0)
        brain.tick(np.full(n, k % 10 < 5), da)
    return brain


def continue_run(brain, ticks=300):
    out = []
    for k in range(ticks):
        out.append(brain.tick(np.full(brain.n_agents, k % 7 < 4), np.full(brain.n_agents, -0.5 if k % 23 == 0 else 0.0)).copy())
    return np.array(out)


def test_snapshot_file_restore_continues_bit_identically(tmp_path):
    brain = exercised_brain()
    path = tmp_path / "brain.npz"
    brain.save(path)
    restored = Brain.load(path)
    assert restored.state.equals(brain.state)
    events_a, events_b = continue_run(brain), continue_run(restored)
    assert np.array_equal(events_a, events_b)
    assert brain.state.equals(restored.state)


def test_snapshot_restore_in_memory(tmp_path):
    brain = exercised_brain()
    snap = brain.snapshot()
    first = continue_run(brain)
    after = brain.snapshot()
    brain.restore(snap)
    assert np.array_equal(continue_run(brain), first)
    assert brain.state.equals(after)


def test_single_agent_replacement_roundtrip():
    brain = exercised_brain(n=3)
    donor = exercised_brain(n=1, ticks=900)
    payload = donor.to_bytes()
    before = brain.snapshot()
    state, *_ = state_io.from_bytes(payload)
    brain.replace_agent(1, state)
    assert brain.state.select(1).equals(donor.state)
    assert brain.state.select([0, 2]).equals(before.select([0, 2]))


def payload_with(mutate, brain=None):
    """A state archive whose manifest or arrays were edited by `mutate(manifest, arrays)`."""
    brain = brain or exercised_brain(n=1)
    zf = zipfile.ZipFile(io.BytesIO(brain.to_bytes()))
    manifest = json.loads(zf.read("manifest.json"))
    arrays = {n[:-4]: np.lib.format.read_array(io.BytesIO(zf.read(n))) for n in zf.namelist() if n.endswith(".npy")}
    mutate(manifest, arrays)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as out:
        out.writestr("manifest.json", json.dumps(manifest))
        for name, value in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, value)
            out.writestr(f"{name}.npy", member.getvalue())
    return buf.getvalue()


def set_array(name, value_fn):
    def mutate(manifest, arrays):
        arrays[name] = value_fn(arrays[name])
    return mutate


BAD_PAYLOADS = {
    "wrong shape": (set_array("w", lambda w: w[:, :4, :4].copy()), "w: shape"),
    "NaN activation": (set_array("y", lambda y: np.where(np.arange(y.size).reshape(y.shape) == 2, np.nan, y)), "NaN"),
    "wrong dtype": (set_array("d", lambda d: d.astype(np.float32)), "dtype"),
    "weight above w_max": (set_array("w", lambda w: np.where(w > 4, 11.0, w)), "outside"),
    "weight below w_init": (set_array("w", lambda w: w * np.where(np.arange(25).reshape(1, 5, 5) == 1, 0.1, 1.0)), "outside"),
    "sign flip": (set_array("w", lambda w: np.where(w < 0, 2.0, w)), "sign"),
    "negative tag": (set_array("c", lambda c: c - 1.0), "tags"),
    "bad behaviour code": (set_array("behaviour", lambda b: b + 7), "behaviour"),
    "missing array": (lambda m, a: a.pop("rng"), "rng.npy is missing"),
    "wrong version": (lambda m, a: m.update(version=99), "version 99"),
    "wrong format": (lambda m, a: m.update(format="something-else"), "format"),
    "unknown parameter": (lambda m, a: m["params"].update(bogus=1), "bogus"),
}


@pytest.mark.parametrize("case", sorted(BAD_PAYLOADS))
def test_malformed_states_are_rejected_and_leave_the_brain_untouched(case):
    mutate, message = BAD_PAYLOADS[case]
    payload = payload_with(mutate)
    running = exercised_brain(n=1, ticks=50)
    before = running.snapshot()
    with pytest.raises(StateError, match=message):
        running.load_state(payload, source="robot-7")
    assert running.state.equals(before)


def test_truncated_and_garbage_files_are_rejected(tmp_path):
    brain = exercised_brain(n=1)
    data = brain.to_bytes()
    for cut in (0, 10, len(data) // 2, len(data) - 5):
        with pytest.raises(StateError, match="robot"):
            state_io.from_bytes(data[:cut], source="robot")
    path = tmp_path / "junk.npz"
    path.write_bytes(b"not a zip at all")
    with pytest.raises(StateError, match="junk.npz"):
        Brain.load(path)
    with pytest.raises(StateError, match="cannot read"):
        Brain.load(tmp_path / "missing.npz")


def test_pickled_arrays_are_refused():
    def mutate(manifest, arrays):
        arrays["y"] = np.array([{"evil": 1}], dtype=object)
    with pytest.raises(StateError, match="y.npy unreadable"):
        state_io.from_bytes(payload_with(mutate))


def test_state_from_a_brain_with_other_parameters_is_rejected():
    other = Brain(seeds=[1], params=BrainParams(tau_c=3.0))
    running = exercised_brain(n=1, ticks=10)
    before = running.snapshot()
    with pytest.raises(StateError, match="parameters differ"):
        running.load_state(other.to_bytes())
    assert running.state.equals(before)


def test_restore_with_wrong_agent_count_is_rejected():
    running = exercised_brain(n=2, ticks=10)
    before = running.snapshot()
    with pytest.raises(StateError, match="agents"):
        running.restore(exercised_brain(n=3, ticks=10).state)
    assert running.state.equals(before)


def test_manifest_is_documented_json():
    zf = zipfile.ZipFile(io.BytesIO(exercised_brain(n=2).to_bytes()))
    manifest = json.loads(zf.read("manifest.json"))
    assert manifest["format"] == state_io.FORMAT_NAME and manifest["version"] == state_io.FORMAT_VERSION
    assert manifest["n_agents"] == 2 and manifest["arrays"]["w"] == {"dtype": "float64", "shape": [2, 5, 5]}


def refused_quickly_and_small(call, match):
    """``call`` raises StateError matching ``match`` within 0.5 s with under 16 MB allocated at the peak."""
    import time
    import tracemalloc
    tracemalloc.start()
    start = time.monotonic()
    try:
        with pytest.raises(StateError, match=match) as err:
            call()
        elapsed, (_, peak) = time.monotonic() - start, tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert elapsed < 0.5 and peak < 16 * 2**20, (elapsed, peak)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("member, mib, match", [
    ("w.npy", 800, r"members unpack to 838\d+ bytes, over the 67108864-byte limit \(refused unread\)"),
    ("w.npy", 40, r"array w.npy declares 41943040 bytes unpacked; 1 agent\(s\) of 5 nodes need at most 4296 \(refused unread\)"),
    ("manifest.json", 40, r"manifest.json unpacks to 41943040 bytes, over the 1048576-byte limit"),
])
def test_a_zip_bomb_is_refused_unread(tmp_path, member, mib, match):
    from tests.zip_bomb import bomb_archive
    brain = Brain(seeds=[1])
    bomb = bomb_archive(brain.to_bytes(), member, mib)
    assert len(bomb) < 2**20                                    # small on the wire: the limit on it does not help
    with zipfile.ZipFile(io.BytesIO(bomb)) as zf, zf.open(member) as real:
        assert real.read(2**20) == bytes(2**20)                 # a real archive of zeros, not just a false header
    refused_quickly_and_small(lambda: state_io.from_bytes(bomb, "bomb.npz"), match)
    path = tmp_path / "bomb.npz"
    path.write_bytes(bomb)
    refused_quickly_and_small(lambda: Brain.load(path), match)
    before = brain.snapshot()
    refused_quickly_and_small(lambda: brain.replace_agent_from_bytes(0, bomb, "bomb"), match)
    assert brain.state.equals(before)


def test_only_stored_or_deflated_members_are_read():
    """zipfile decompresses a bzip2 or LZMA chunk whole before cutting it at the declared size."""
    good = Brain(seeds=[1]).to_bytes()
    buf = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(good)) as src, zipfile.ZipFile(buf, "w", zipfile.ZIP_BZIP2) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info))
    with pytest.raises(StateError, match="uses compression method 12; only stored"):
        state_io.from_bytes(buf.getvalue())
    stored = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(good)) as src, zipfile.ZipFile(stored, "w", zipfile.ZIP_STORED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info))
    assert state_io.from_bytes(stored.getvalue())[0].equals(state_io.from_bytes(good)[0])


def test_the_same_state_gives_the_same_bytes_at_any_time(monkeypatch, tmp_path):
    """Byte-reproducible files (issue 17): no member carries the time it was written; a save, load and
    save again gives the same file; members are in the documented order, stored, dated 1980-01-01."""
    import time as time_module
    brain = exercised_brain()
    monkeypatch.setattr(time_module, "time", lambda: 1_700_000_000.0)    # zipfile's default member date
    first = brain.to_bytes(meta={"seed": 3})
    monkeypatch.setattr(time_module, "time", lambda: 1_800_000_000.0)
    assert brain.to_bytes(meta={"seed": 3}) == first
    monkeypatch.undo()
    path, again = tmp_path / "a.npz", tmp_path / "b.npz"
    brain.save(path, meta={"seed": 3})
    Brain.load(path).save(again, meta=state_io.load(path)[3])
    assert path.read_bytes() == again.read_bytes() == first
    with zipfile.ZipFile(io.BytesIO(first)) as zf:
        infos = zf.infolist()
    assert [i.filename for i in infos] == ["manifest.json"] + [f"{name}.npy" for name in state_io.ARRAY_SPECS]
    assert {(i.date_time, i.compress_type, i.create_system, i.external_attr >> 16) for i in infos} == {
        ((1980, 1, 1, 0, 0, 0), zipfile.ZIP_STORED, 3, 0o100644)}
