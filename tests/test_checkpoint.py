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
