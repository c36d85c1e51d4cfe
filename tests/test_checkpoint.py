"""Checkpoint files: exact round trip, atomic writes, clear errors on corrupted or foreign files."""

from __future__ import annotations

import numpy as np
import pytest
from lbspline_rs._checkpoint import CheckpointError, load_checkpoint, save_checkpoint


def _state(seed=0):
    rng = np.random.default_rng(seed)
    return {"points": rng.normal(size=(100, 3)), "ids": np.arange(100, dtype=np.int64), "flags": rng.random(100) > 0.5}


def test_round_trip_is_bit_exact(tmp_path):
    arrays = _state()
    meta = {"time": 0.1 + 0.2, "step": 3, "options": {"dt": 1e-3}}
    path = save_checkpoint(tmp_path / "a.npz", "Evolver", arrays, meta)
    back, meta2 = load_checkpoint(path, "Evolver")
    assert meta2 == meta and meta2["time"] == 0.1 + 0.2
    for name, arr in arrays.items():
        assert back[name].dtype == arr.dtype
        assert back[name].tobytes() == arr.tobytes()


def test_no_temporary_files_left_and_overwrite_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "state.npz"
    save_checkpoint(path, "Evolver", _state(1), {"step": 1})
    before = path.read_bytes()

    # A failure in the middle of writing must leave the previous checkpoint intact.
    import numpy

    def broken_savez(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(numpy, "savez", broken_savez)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, "Evolver", _state(2), {"step": 2})
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.npz"]


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda b: b[: len(b) // 2], "not a readable"),
        (lambda b: b"hello world", "not a readable"),
        (lambda b: b[:200] + bytes([b[200] ^ 0xFF]) + b[201:], None),
    ],
)
def test_corrupted_files_raise_checkpoint_error(tmp_path, damage, message):
    path = tmp_path / "c.npz"
    save_checkpoint(path, "Evolver", _state(), {"step": 1})
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(path, "Evolver")


def test_payload_corruption_fails_the_checksum(tmp_path):
    path = tmp_path / "d.npz"
    arrays = {"points": np.zeros((1000, 3))}
    save_checkpoint(path, "Evolver", arrays, {})
    raw = bytearray(path.read_bytes())
    # Flip one byte inside the (uncompressed) float payload of the points array.
    at = raw.find(np.zeros(8).tobytes() * 8) + 16
    raw[at] ^= 0x01
    path.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError):
        load_checkpoint(path, "Evolver")


def test_foreign_files_are_named(tmp_path):
    npz = tmp_path / "plain.npz"
    np.savez(npz, x=np.arange(3))
    with pytest.raises(CheckpointError, match="not an lbspline_rs checkpoint"):
        load_checkpoint(npz, "Evolver")
    other = tmp_path / "other.npz"
    save_checkpoint(other, "Geometry", {"x": np.arange(3)}, {})
    with pytest.raises(CheckpointError, match="expected 'Evolver'"):
        load_checkpoint(other, "Evolver")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.npz", "Evolver")


# --- issue 8: damaged files of a real Evolver, atomic replace, foreign contents --------------------

import json  # noqa: E402
import os  # noqa: E402

import lbspline_rs as lb  # noqa: E402
from lbspline_rs import shapes  # noqa: E402


@pytest.fixture(scope="module")
def evolver_file(tmp_path_factory):
    ev = lb.Evolver(shapes.sphere(300).points, dt=1e-4, density="auto")
    ev.step(2)
    path = tmp_path_factory.mktemp("ck") / "ev.npz"
    ev.save(path)
    return path, ev


def _load_or_error(path):
    """Loading a damaged file gives a CheckpointError or the exact saved state, nothing else."""
    try:
        return lb.Evolver.load(path)
    except CheckpointError as exc:
        assert str(exc).startswith("path: ")
        return None


def test_every_truncation_of_an_evolver_checkpoint_is_a_checkpoint_error(evolver_file, tmp_path):
    path, _ = evolver_file
    raw = path.read_bytes()
    bad = tmp_path / "cut.npz"
    for cut in np.unique(np.r_[0, 1, 10, np.linspace(0, len(raw) - 1, 120).astype(int), len(raw) - 1]):
        bad.write_bytes(raw[:cut])
        with pytest.raises(CheckpointError):
            lb.Evolver.load(bad)


def test_byte_flips_anywhere_give_a_checkpoint_error_or_the_exact_state(evolver_file, tmp_path):
    """Flips in the zip structure used to escape as NotImplementedError, RuntimeError ('encrypted')
    or tokenize.TokenError (the .npy header parser); now all are CheckpointError. Flips in fields
    that nothing reads (e.g. timestamps) may load: then the state must be exactly the saved one."""
    path, ev = evolver_file
    raw = path.read_bytes()
    bad = tmp_path / "flip.npz"
    rng = np.random.default_rng(0)
    payload = rng.integers(2000, len(raw) - 2000, 150)  # mostly array data: must all be detected
    positions = np.r_[np.arange(0, 200), payload, np.arange(len(raw) - 700, len(raw))]
    loaded = errors = 0
    missed_payload = 0
    for pos in positions:
        b = bytearray(raw)
        b[pos] ^= int(rng.integers(1, 256))
        bad.write_bytes(bytes(b))
        back = _load_or_error(bad)
        if back is None:
            errors += 1
            continue
        loaded += 1
        missed_payload += int(pos in payload)
        assert back.points.tobytes() == ev.points.tobytes() and back.time == ev.time
        assert back.stats == ev.stats
    assert errors > 0 and missed_payload <= 0.05 * len(payload), (loaded, errors, missed_payload)


def _rewrite_header(path, out, edit):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(arrays.pop("__meta__").tobytes().decode())
    header = edit(header)
    np.savez(out, __meta__=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8), **arrays)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda h: {**h, "format": "other-lib"}, "not an lbspline_rs checkpoint"),
        (lambda h: {**h, "version": 99}, "version 99"),
        (lambda h: {**h, "kind": "Geometry"}, "expected 'Evolver'"),
        (lambda h: {**h, "sha256": "0" * 64}, "checksum"),
        (lambda h: [1, 2, 3], "not a JSON object"),
        (lambda h: {k: v for k, v in h.items() if k != "meta"}, "no metadata"),
        (lambda h: {**h, "meta": {"law": {"kind": "mcf", "params": [1.0]}}}, "no Evolver options"),
        (lambda h: {**h, "meta": {**h["meta"], "law": {"kind": "willmore", "params": []}}}, "unknown velocity law"),
        (lambda h: {**h, "meta": {**h["meta"], "options": {**h["meta"]["options"], "warp": 9}}}, "options"),
    ],
)
def test_foreign_or_edited_headers_are_named(evolver_file, tmp_path, edit, message):
    path, _ = evolver_file
    out = tmp_path / "edited.npz"
    _rewrite_header(path, out, edit)
    with pytest.raises(CheckpointError, match=message):
        lb.Evolver.load(out)


def test_other_files_are_refused(tmp_path):
    import zipfile

    zpath = tmp_path / "other.zip"
    with zipfile.ZipFile(zpath, "w") as z:
        z.writestr("readme.txt", "hello")
    with pytest.raises(CheckpointError):
        lb.Evolver.load(zpath)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, __meta__=np.array([{"format": "lbspline_rs-checkpoint"}], dtype=object))
    with pytest.raises(CheckpointError):  # never unpickled
        lb.Evolver.load(pickled)
    with pytest.raises(FileNotFoundError):
        lb.Evolver.load(tmp_path / "missing.npz")


def test_save_is_a_temp_file_in_the_same_folder_then_replace(tmp_path, monkeypatch):
    """Evolver.save writes a complete temporary file next to the target and renames it over it."""
    ev = lb.Evolver(shapes.sphere(300).points, dt=1e-4)
    target = tmp_path / "state.npz"
    ev.save(target)
    old = target.read_bytes()
    calls = []
    real_replace = os.replace

    def spy(src, dst):
        src, dst = os.fspath(src), os.fspath(dst)
        calls.append((src, dst))
        assert os.path.dirname(src) == os.path.dirname(dst) == str(tmp_path)
        assert target.read_bytes() == old  # the previous checkpoint is untouched until the rename
        load_checkpoint(src, "Evolver")  # the temporary file is already complete and valid
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", spy)
    ev.step()
    ev.save(target)
    assert len(calls) == 1 and calls[0][1] == str(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.npz"]
    assert lb.Evolver.load(target).step_count == 1


def test_a_failed_save_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    ev = lb.Evolver(shapes.sphere(300).points, dt=1e-4)
    target = tmp_path / "state.npz"
    ev.save(target)
    old = target.read_bytes()

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    ev.step()
    with pytest.raises(OSError):
        ev.save(target)
    assert target.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.npz"]
