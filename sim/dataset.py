"""Demonstrations in the robomimic HDF5 layout: the in-memory `Demo` and `save_demos`/`load_demos`.

File layout (what robomimic's ``get_dataset_info.py`` and ``SequenceDataset`` read)::

    data/                      attrs: total (int), env_args (JSON: env_name, type, env_kwargs)
      demo_<i>/                attrs: num_samples, mode, operator, success, action_scale, ...
        obs/<key>              (N, D) float32, keys `OBS_KEYS` (+ extras)
        next_obs/<key>         (N, D) float32, obs shifted one sample, last sample repeated
        actions                (N, A) float32 in [-1, 1], normalised reference deltas
        rewards, dones         (N,) float64
        states                 (N, S) float64 from ``mj_getState`` (mjSTATE_FULLPHYSICS)
    mask/<filter_key>          (M,) bytes demo names, e.g. ``mask/successful``

Files are written with ``libver="latest"`` (so robomimic's SWMR open works) and Fletcher-32
checksums on every dataset, so truncation and flipped bytes are detected on load. This module never
imports MuJoCo.
"""

from __future__ import annotations

import io
import json
import os
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from sim.atomic_write import write_file_atomic
from sim.demo_actions import (
    DEFAULT_ACTION_BOUNDS,
    ActionBounds,
    actions_to_deltas,
    reference_actions,
)
from sim.demo_confine import check_file, check_path
from sim.demo_errors import DemoFileError, InvalidDemoError
from sim.demo_schema import FIXED_DIMS, OBS_KEYS, PER_ARM_DIMS, schema_problem

__all__ = [
    "DEFAULT_ACTION_BOUNDS", "FIXED_DIMS", "OBS_KEYS", "PER_ARM_DIMS", "ActionBounds", "Demo",
    "DemoFile", "DemoFileError", "InvalidDemoError", "actions_to_deltas", "encode_demos",
    "load_demos", "reference_actions", "save_demos", "state_qpos", "write_file_atomic",
]  # fmt: skip

ENV_NAME = "BimanualInsertion"
ENV_TYPE = 101
"""`env_args["type"]`: deliberately no robomimic ``EnvType`` (robomimic reads, cannot rebuild)."""
_DEMO_NAME = re.compile(r"demo_(\d+)")


@dataclass
class Demo:
    """One demonstration, N samples at a fixed rate.

    `actions` row t maps back to ``ref_pose[t+1] - ref_pose[t]`` through attrs ``action_scale`` and
    ``action_offset`` (see `actions_to_deltas`); the last row is zero.
    """

    obs: dict[str, np.ndarray]
    """key -> shape (N, D)."""
    actions: np.ndarray
    """shape (N, A), A = 7 n_arms, values in [-1, 1]."""
    states: np.ndarray
    """shape (N, S) flattened MuJoCo states."""
    attrs: dict[str, object] = field(default_factory=dict)
    """mode, operator, success, action_scale, action_offset, scene, tolerance_mm, ..."""

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.actions.shape[0])

    @property
    def n_arms(self) -> int:
        """Arms in the demo, from the ``joint_pos`` width."""
        return int(np.shape(self.obs["joint_pos"])[1]) // PER_ARM_DIMS["joint_pos"]

    def validate(self) -> None:
        """Raise `InvalidDemoError` naming the first schema violation."""
        problem = schema_problem(self.obs, self.actions, self.states, self.attrs)
        if problem is not None:
            raise InvalidDemoError(problem)


@dataclass(frozen=True)
class DemoFile:
    """The content of one demo file; iterate, ``len()``, index by position or demo name."""

    path: Path
    names: tuple[str, ...]
    """Demo group names in increasing index order, e.g. ``("demo_0", "demo_1")``."""
    demos: tuple[Demo, ...]
    env_args: dict[str, object]
    """``{"env_name": str, "type": int, "env_kwargs": dict}``."""
    masks: dict[str, tuple[str, ...]]
    """Filter key -> demo names (``mask/successful`` always present)."""

    def __len__(self) -> int:
        return len(self.demos)

    def __iter__(self) -> Iterator[Demo]:
        return iter(self.demos)

    def __getitem__(self, key: int | str) -> Demo:
        if isinstance(key, str):
            if key not in self.names:
                raise KeyError(f"no demo named {key!r} in {self.path}; have {list(self.names)}")
            return self.demos[self.names.index(key)]
        return self.demos[key]

    def subset(self, filter_key: str) -> tuple[Demo, ...]:
        """Demos listed under ``mask/<filter_key>``."""
        if filter_key not in self.masks:
            raise KeyError(f"no filter key {filter_key!r} in {self.path}; have {list(self.masks)}")
        return tuple(self[name] for name in self.masks[filter_key])


def state_qpos(demo: Demo) -> np.ndarray:
    """Joint positions shape (N, nq) out of ``mjSTATE_FULLPHYSICS`` states (time comes first)."""
    nq = demo.attrs.get("nq")
    if not isinstance(nq, int) or demo.states.shape[1] < 1 + nq:
        raise InvalidDemoError(f"demo needs attr nq (int) and states with > nq columns, got {nq!r}")
    return demo.states[:, 1 : 1 + nq]


# --- writing -------------------------------------------------------------------------------------


def _write_str_attr(attrs: h5py.AttributeManager, key: str, value: str) -> None:
    """Fixed-length UTF-8 string, kept in the checksummed object header (vlen lives in a heap)."""
    raw = value.encode("utf-8") or b"\x00"
    attrs.create(key, data=raw, dtype=h5py.string_dtype("utf-8", len(raw)))


def _write_attrs(group: h5py.Group, attrs: Mapping[str, object]) -> None:
    as_json: list[str] = []
    for key, value in attrs.items():
        if isinstance(value, str):
            _write_str_attr(group.attrs, key, value)
        elif isinstance(value, bool | np.bool_):
            group.attrs[key] = np.bool_(value)
        elif isinstance(value, int | float | np.number) or (
            isinstance(value, np.ndarray) and value.dtype.kind in "biuf"
        ):
            group.attrs[key] = value
        else:
            try:
                _write_str_attr(group.attrs, key, json.dumps(value))
            except TypeError as exc:
                kind = type(value).__name__
                raise InvalidDemoError(f"attr {key!r}: cannot store a {kind}") from exc
            as_json.append(key)
    _write_str_attr(group.attrs, "json_attrs", json.dumps(as_json))


def _dataset(group: h5py.Group, name: str, data: np.ndarray) -> None:
    chunks = tuple(max(1, s) for s in data.shape)
    maxshape = (None, *data.shape[1:])
    group.create_dataset(name, data=data, chunks=chunks, maxshape=maxshape, fletcher32=True)


def save_demos(
    path: str | os.PathLike[str],
    demos: Sequence[Demo],
    *,
    env_kwargs: Mapping[str, object] | None = None,
    masks: Mapping[str, Sequence[int]] | None = None,
) -> Path:
    """Write demos atomically: ``encode_demos`` in memory, then ``write_file_atomic``.

    Args:
        path: target ``.hdf5`` file; replaced whole or left untouched.
        demos, env_kwargs, masks: as for `encode_demos`.

    Raises:
        InvalidDemoError: a demo breaks the schema (nothing is written).
        OSError: the file could not be written (``errno.ENOSPC`` when the disk is full, checked
            before anything is written); the target is untouched and no temp file is left.
    """
    return write_file_atomic(path, encode_demos(demos, env_kwargs=env_kwargs, masks=masks))


def encode_demos(
    demos: Sequence[Demo],
    *,
    env_kwargs: Mapping[str, object] | None = None,
    masks: Mapping[str, Sequence[int]] | None = None,
) -> bytes:
    """The bytes of a demo file, built in memory (libhdf5 never writes to disk, so a full disk
    surfaces as a plain ``OSError`` of ``write_file_atomic``, never inside libhdf5).

    Args:
        demos: at least one demo; they are named ``demo_0 .. demo_<n-1>``.
        env_kwargs: stored in ``env_args``; None takes scene, tolerance_mm and start_margin_m from
            the first demo's attrs.
        masks: extra filter keys -> demo indices; ``successful`` is always written from the
            demos' ``success`` attr.

    Raises:
        InvalidDemoError: a demo breaks the schema.
    """
    if not demos:
        raise InvalidDemoError("save_demos needs at least one demo, got 0")
    for i, demo in enumerate(demos):
        problem = schema_problem(demo.obs, demo.actions, demo.states, demo.attrs)
        if problem is not None:
            raise InvalidDemoError(f"demo {i}: {problem}")
    if env_kwargs is None:
        keys = ("scene", "tolerance_mm", "start_margin_m")
        env_kwargs = {k: demos[0].attrs[k] for k in keys if k in demos[0].attrs}
    names = [f"demo_{i}" for i in range(len(demos))]
    all_masks: dict[str, Sequence[int]] = {
        "successful": [i for i, d in enumerate(demos) if d.attrs["success"]]
    }
    all_masks.update(masks or {})
    for key, indices in all_masks.items():
        if any(not 0 <= i < len(demos) for i in indices):
            n = len(demos)
            raise InvalidDemoError(f"mask {key!r}: indices must be in [0, {n}), got {indices}")
    env_args = {"env_name": ENV_NAME, "type": ENV_TYPE, "env_kwargs": dict(env_kwargs)}
    buffer = io.BytesIO()
    with h5py.File(buffer, "w", libver="latest") as f:
        data = f.create_group("data")
        data.attrs["total"] = int(sum(d.n_samples for d in demos))
        _write_str_attr(data.attrs, "env_args", json.dumps(env_args))
        for name, demo in zip(names, demos, strict=True):
            _write_demo(data.create_group(name), demo)
        mask = f.create_group("mask")
        for key, indices in all_masks.items():
            _dataset(mask, key, np.array([names[i].encode() for i in indices], dtype="S16"))
    return buffer.getvalue()


def _write_demo(group: h5py.Group, demo: Demo) -> None:
    group.attrs["num_samples"] = demo.n_samples
    _write_attrs(group, demo.attrs)
    obs, next_obs = group.create_group("obs"), group.create_group("next_obs")
    for key, value in demo.obs.items():
        _dataset(obs, key, value)
        _dataset(next_obs, key, np.concatenate([value[1:], value[-1:]], axis=0))
    _dataset(group, "actions", demo.actions)
    _dataset(group, "states", demo.states)
    success = bool(demo.attrs["success"])
    rewards = np.zeros(demo.n_samples)
    rewards[-1] = float(success)
    dones = np.zeros(demo.n_samples)
    dones[-1] = 1.0
    _dataset(group, "rewards", rewards)
    _dataset(group, "dones", dones)


# --- reading -------------------------------------------------------------------------------------


def _read_attr(value: object) -> object:
    if isinstance(value, bytes):
        return value.rstrip(b"\x00").decode("utf-8")
    return value.item() if isinstance(value, np.bool_ | np.number) else value


def _read_attrs(group: h5py.Group) -> dict[str, object]:
    raw = {k: _read_attr(v) for k, v in group.attrs.items()}
    as_json = json.loads(str(raw.pop("json_attrs", "[]")))
    raw.pop("num_samples", None)
    return {k: json.loads(str(v)) if k in as_json else v for k, v in raw.items()}


def load_demos(path: str | os.PathLike[str]) -> DemoFile:
    """Read and validate a demo file.

    The file is checked first (``sim.demo_confine``): no symlinked path, no links, external or
    virtual storage, and no dataset declaring more than it stores, so nothing outside the file
    is read and memory stays in proportion to the file's size.

    Raises:
        DemoFileError: naming the file and the problem (unreadable, truncated, checksum mismatch,
            missing key, wrong dtype or shape, not confined to itself).
    """
    path = Path(path)
    check_path(path)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise DemoFileError(path, f"not a readable HDF5 file ({exc})") from exc
    try:
        with f:
            check_file(path, f)  # before any data is read
            return _read_file(path, f)
    except DemoFileError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError, MemoryError) as exc:
        raise DemoFileError(path, f"corrupt or unreadable content ({exc})") from exc


def _need(path: Path, ok: bool, problem: str) -> None:
    if not ok:
        raise DemoFileError(path, problem)


def _read_file(path: Path, f: h5py.File) -> DemoFile:
    _need(path, isinstance(f.get("data"), h5py.Group), "missing group 'data'")
    data = f["data"]
    for name in data:
        ok = bool(_DEMO_NAME.fullmatch(name))
        _need(path, ok, f"unexpected member 'data/{name}' (want demo_<int>)")
    _need(path, len(data) > 0, "group 'data' holds no demos")
    names = sorted(data, key=lambda n: int(n[5:]))
    try:
        env_args = json.loads(str(_read_attr(data.attrs["env_args"])))
    except (KeyError, ValueError, TypeError, AttributeError):
        raise DemoFileError(path, "data.attrs['env_args'] missing or not JSON") from None
    kinds = {"env_name": str, "type": int, "env_kwargs": dict}
    ok = isinstance(env_args, dict) and all(
        isinstance(env_args.get(k), t) for k, t in kinds.items()
    )
    _need(path, ok, "env_args must hold env_name (str), type (int) and env_kwargs (object)")
    demos = tuple(_read_demo(path, data[name], name) for name in names)
    total, n_total = _read_attr(data.attrs.get("total")), sum(d.n_samples for d in demos)
    _need(
        path,
        total == n_total,
        f"data.attrs['total'] is {total!r}, the demos hold {n_total} samples",
    )
    masks: dict[str, tuple[str, ...]] = {}
    for key, ds in f["mask"].items() if "mask" in f else ():
        ok = isinstance(ds, h5py.Dataset) and ds.dtype.kind == "S"
        _need(path, ok, f"mask/{key} must be bytes")
        masks[key] = tuple(x.decode() for x in ds[()])
        unknown = sorted(set(masks[key]) - set(names))
        _need(path, not unknown, f"mask/{key} names unknown demos {unknown}")
    _need(path, "successful" in masks, "missing dataset 'mask/successful'")
    return DemoFile(path=path, names=tuple(names), demos=demos, env_args=env_args, masks=masks)


def _read_demo(path: Path, group: h5py.Group, name: str) -> Demo:
    def array(key: str) -> np.ndarray:
        ds = group.get(key)
        _need(path, isinstance(ds, h5py.Dataset), f"missing dataset 'data/{name}/{key}'")
        values: np.ndarray = ds[()]
        return values

    for sub in ("obs", "next_obs"):
        ok = isinstance(group.get(sub), h5py.Group)
        _need(path, ok, f"missing group 'data/{name}/{sub}'")
    obs = {key: array(f"obs/{key}") for key in group["obs"]}
    demo = Demo(obs=obs, actions=array("actions"), states=array("states"), attrs=_read_attrs(group))
    problem = schema_problem(demo.obs, demo.actions, demo.states, demo.attrs)
    _need(path, problem is None, f"data/{name}: {problem}")
    n = demo.n_samples
    ok = group.attrs.get("num_samples") == n
    _need(path, ok, f"data/{name} attr num_samples != {n} samples")
    for key, value in obs.items():
        nxt = array(f"next_obs/{key}")
        ok = nxt.shape == value.shape and nxt.dtype == value.dtype
        _need(path, ok, f"data/{name}/next_obs/{key} must match obs/{key}")
    for key in ("rewards", "dones"):
        _need(path, array(key).shape == (n,), f"data/{name}/{key} must have shape ({n},)")
    return demo
