"""Model files: one ``.npz`` holding named float arrays plus a JSON header, never pickle.

Loading uses ``np.load(allow_pickle=False)`` so a file can never execute code. The JSON header
(stored as UTF-8 bytes under ``__meta__``) names the schema, the format version and the model
kind; any problem — missing file, not a zip, wrong schema, missing or mis-shaped arrays — raises
:class:`~learning.errors.ModelFileError` naming the file.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from learning.errors import ModelFileError

SCHEMA = "bimanual.learning.model"
VERSION = 1
_META = "__meta__"


def save_model_file(
    path: str | Path, *, kind: str, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
) -> Path:
    """Write ``arrays`` and the JSON header ``{schema, version, kind, **meta}`` to ``path``.

    The suffix ``.npz`` is appended when missing; returns the path written.
    """
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    header = {"schema": SCHEMA, "version": VERSION, "kind": kind, **meta}
    blob = np.frombuffer(json.dumps(header, sort_keys=True).encode("utf-8"), dtype=np.uint8)
    for name, a in arrays.items():
        if np.asarray(a).dtype == object:
            raise TypeError(f"array {name!r}: expected a numeric array, got dtype=object")
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as fh:
        contents = {_META: blob, **{k: np.asarray(v) for k, v in arrays.items()}}
        np.savez(fh, allow_pickle=False, **contents)
    return path


def load_model_file(
    path: str | Path, *, kind: str | None = None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read a model file; returns (header, arrays). ``kind`` (when given) must match the header."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: expected a model file, got no such file")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise ModelFileError(
            f"{path}: expected an .npz model file, got unreadable data ({exc})"
        ) from exc
    if _META not in arrays:
        raise ModelFileError(
            f"{path}: expected a '{_META}' JSON header, got arrays {sorted(arrays)}"
        )
    try:
        header = json.loads(arrays.pop(_META).astype(np.uint8).tobytes().decode("utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise ModelFileError(
            f"{path}: expected a JSON header, got undecodable bytes ({exc})"
        ) from exc
    if not isinstance(header, dict) or header.get("schema") != SCHEMA:
        got = header.get("schema") if isinstance(header, dict) else type(header).__name__
        raise ModelFileError(f"{path}: expected schema {SCHEMA!r}, got {got!r}")
    if header.get("version") != VERSION:
        raise ModelFileError(
            f"{path}: expected format version {VERSION}, got {header.get('version')!r}"
        )
    if kind is not None and header.get("kind") != kind:
        raise ModelFileError(f"{path}: expected a {kind!r} model, got {header.get('kind')!r}")
    return header, arrays


def require(
    path: str | Path,
    header: Mapping[str, Any],
    arrays: Mapping[str, np.ndarray],
    *,
    meta: Mapping[str, type | tuple[type, ...]],
    shapes: Mapping[str, tuple[int | None, ...]],
) -> None:
    """Check header field types and array shapes (None = any length); raise ModelFileError."""
    for key, typ in meta.items():
        if key not in header or not isinstance(header[key], typ):
            got = type(header[key]).__name__ if key in header else "nothing"
            raise ModelFileError(f"{path}: expected header field {key!r} of type {typ}, got {got}")
    for key, shape in shapes.items():
        if key not in arrays:
            raise ModelFileError(f"{path}: expected array {key!r}, got arrays {sorted(arrays)}")
        a = arrays[key]
        ok = a.ndim == len(shape) and all(
            s is None or s == n for s, n in zip(shape, a.shape, strict=True)
        )
        if not ok or not np.issubdtype(a.dtype, np.number):
            raise ModelFileError(
                f"{path}: expected array {key!r} of shape {shape}, got {a.shape} {a.dtype}"
            )
        if not np.all(np.isfinite(a)):
            raise ModelFileError(f"{path}: expected finite values in {key!r}, got NaN/inf")
