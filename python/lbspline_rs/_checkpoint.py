"""Checkpoint files: a versioned, checksummed ``.npz`` of named arrays plus JSON metadata.

Writes are atomic (temporary file in the same folder, then ``os.replace``), so an interrupted save
never leaves a truncated checkpoint behind. Loading a corrupted or foreign file raises
:class:`CheckpointError` (a ``ValueError``) that says what is wrong.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["CheckpointError", "save_checkpoint", "load_checkpoint", "FORMAT", "FORMAT_VERSION"]

FORMAT = "lbspline_rs-checkpoint"
FORMAT_VERSION = 1
_META = "__meta__"


class CheckpointError(ValueError):
    """The file is not a readable lbspline_rs checkpoint (corrupted, truncated or foreign)."""


def _digest(arrays: dict[str, NDArray[Any]]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        arr = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(arr.dtype).encode())
        h.update(repr(arr.shape).encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def save_checkpoint(
    path: str | os.PathLike[str], kind: str, arrays: dict[str, NDArray[Any]], meta: dict[str, Any]
) -> Path:
    """Atomically write ``arrays`` and JSON-serialisable ``meta`` to ``path``.

    Parameters
    ----------
    path : path-like
        Destination; its folder must exist.
    kind : str
        What the checkpoint holds (e.g. ``"Evolver"``); checked again on load.
    arrays : dict of str to ndarray
        Exact state (stored bit for bit, no compression loss).
    meta : dict
        Scalars and options; must be JSON-serialisable.
    """
    path = Path(path)
    if _META in arrays:
        raise ValueError(f"arrays: the name {_META!r} is reserved")
    header = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "kind": kind,
        "sha256": _digest(arrays),
        "meta": meta,
    }
    encoded = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    folder = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            payload: dict[str, Any] = {_META: encoded, **arrays}  # the header first, as it is read
            np.savez(fh, **payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def load_checkpoint(path: str | os.PathLike[str], kind: str) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
    """Read a checkpoint written by :func:`save_checkpoint`; returns ``(arrays, meta)``.

    Raises
    ------
    FileNotFoundError
        When ``path`` does not exist.
    CheckpointError
        When the file is not a checkpoint, is of another kind or version, or fails its checksum.
    """
    path = Path(path)
    raw = path.read_bytes()
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except Exception as exc:  # zipfile and the .npy parser raise many types on damaged bytes
        raise CheckpointError(
            f"path: {path} is not a readable lbspline_rs checkpoint ({type(exc).__name__}: {exc})"
        ) from None
    if _META not in arrays:
        raise CheckpointError(f"path: {path} is an .npz file but not an lbspline_rs checkpoint")
    try:
        header = json.loads(arrays.pop(_META).tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"path: {path} has an unreadable header ({exc})") from None
    if not isinstance(header, dict):
        raise CheckpointError(f"path: {path} has an unreadable header (not a JSON object)")
    if header.get("format") != FORMAT:
        raise CheckpointError(f"path: {path} is not an lbspline_rs checkpoint (format {header.get('format')!r})")
    if header.get("version") != FORMAT_VERSION:
        raise CheckpointError(
            f"path: {path} has checkpoint version {header.get('version')}, this build reads {FORMAT_VERSION}"
        )
    if header.get("kind") != kind:
        raise CheckpointError(f"path: {path} holds a {header.get('kind')!r} checkpoint, expected {kind!r}")
    if header.get("sha256") != _digest(arrays):
        raise CheckpointError(f"path: {path} fails its checksum: the file is corrupted")
    if not isinstance(header.get("meta"), dict):
        raise CheckpointError(f"path: {path} has no metadata")
    return arrays, header["meta"]
