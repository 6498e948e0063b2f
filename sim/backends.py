"""Where independent jobs (evaluation trials, demo recordings) run: this process, a local process
pool, or a Ray cluster.

One seam for every caller: ``map_unordered(fn, items, config=...)`` applies a picklable
module-level ``fn`` to each item and yields ``(index, result)`` as jobs finish, in completion
order. Every job carries its own seed, so the results do not depend on the backend, the number
of workers or the order of completion; callers sort by index.

Cancel (Ctrl-C in the driver, or closing the generator) stops every outstanding job: local
workers ignore SIGINT and are terminated by the driver; Ray tasks are cancelled with
``force=True``. A local Ray instance started here is shut down again; a cluster joined through
``ray_address`` is left running.

This module imports neither MuJoCo nor Ray at import time; Ray is the optional extra
``pip install -e '.[ray]'``.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import cache
from multiprocessing import get_context
from typing import Any, Literal, TypeVar, get_args

from sim.config_flags import ConfigFlags
from sim.errors import SimError

BackendKind = Literal["local", "ray"]
BACKENDS: tuple[BackendKind, ...] = get_args(BackendKind)
"""Backend names, as ``--backend`` accepts them."""

T = TypeVar("T")
R = TypeVar("R")


class BackendError(SimError, RuntimeError):
    """A backend that cannot run: unknown name, Ray missing, or a cluster that cannot be reached."""


@dataclass(frozen=True, kw_only=True)
class BackendConfig:
    """How to run a batch of independent jobs."""

    kind: BackendKind = "local"
    """``local`` (this machine's processes) or ``ray`` (one Ray task per job)."""
    workers: int = 1
    """``local``: worker processes (<= 1: run in this process). ``ray`` without an address: CPUs
    of the local Ray instance started for the batch. Ignored when joining a cluster."""
    ray_address: str | None = None
    """Ray cluster to join (``auto``, ``HOST:6379`` or ``ray://HOST:10001``); None → start a
    local instance with ``workers`` CPUs."""

    def __post_init__(self) -> None:
        if self.kind not in BACKENDS:
            raise BackendError(f"backend: expected one of {BACKENDS}, got {self.kind!r}")
        if self.ray_address is not None and self.kind != "ray":
            raise BackendError(f"ray_address given for backend {self.kind!r}: expected 'ray'")


def map_unordered(
    fn: Callable[[T], R], items: Sequence[T], *, config: BackendConfig
) -> Iterator[tuple[int, R]]:
    """``(i, fn(items[i]))`` for every item, as jobs finish; a job's exception propagates."""
    if config.kind == "ray":
        return _map_ray(fn, items, config)
    if config.workers <= 1 or len(items) <= 1:
        return ((i, fn(item)) for i, item in enumerate(items))
    return _map_pool(fn, items, config.workers)


def _ignore_sigint() -> None:
    """Pool initialiser: Ctrl-C goes to the driver, which terminates the pool."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _indexed(job: tuple[Callable[[Any], Any], int, Any]) -> tuple[int, Any]:
    fn, i, item = job
    return i, fn(item)


_SESSION_POOL: dict[int, Any] = {}
"""The process pool kept by `backend_session` (workers → pool), reused by every batch in it."""


def _new_pool(workers: int) -> Any:
    return get_context("spawn").Pool(workers, initializer=_ignore_sigint)


def _map_pool(fn: Callable[[T], R], items: Sequence[T], workers: int) -> Iterator[tuple[int, R]]:
    kept = _SESSION_POOL.get(workers)
    pool = kept if kept is not None else _new_pool(min(workers, len(items)))
    finished = False
    try:
        jobs = [(fn, i, item) for i, item in enumerate(items)]
        yield from pool.imap_unordered(_indexed, jobs)
        finished = True
    finally:
        if not finished:  # Ctrl-C, a failed job or an abandoned generator: stop the running jobs
            pool.terminate()
            pool.join()
            _SESSION_POOL.pop(workers, None)
        elif kept is None:
            pool.close()
            pool.join()


def _ray() -> Any:
    try:
        import ray
    except ImportError:
        raise BackendError("backend 'ray': Ray is not installed; pip install -e '.[ray]'") from None
    return ray


@contextlib.contextmanager
def backend_session(config: BackendConfig) -> Iterator[None]:
    """Keep the workers of ``config`` for several batches (``bimanual reproduce``): one local
    process pool (worker-side caches survive between batches) or one Ray connection. A no-op
    for a single local worker or when Ray is already initialised."""
    if config.kind == "local":
        if config.workers <= 1 or config.workers in _SESSION_POOL:
            yield
            return
        _SESSION_POOL[config.workers] = _new_pool(config.workers)
        try:
            yield
        finally:
            pool = _SESSION_POOL.pop(config.workers, None)
            if pool is not None:
                pool.terminate()
                pool.join()
        return
    ray = _ray()
    started = _ray_init(ray, config)
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def _ray_init(ray: Any, config: BackendConfig) -> bool:
    """Connect (or start a local instance); True when this call did so."""
    if ray.is_initialized():
        return False
    local = config.ray_address is None
    try:
        ray.init(
            address=config.ray_address,
            num_cpus=max(1, config.workers) if local else None,
            include_dashboard=False,
            log_to_driver=False,
            logging_level="ERROR",
        )
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = config.ray_address or "a local instance"
        raise BackendError(f"backend 'ray': cannot start or join {where}: {exc}") from exc
    return True


def _call(fn: Callable[[Any], Any], item: Any) -> Any:
    return fn(item)


def _map_ray(
    fn: Callable[[T], R], items: Sequence[T], config: BackendConfig
) -> Iterator[tuple[int, R]]:
    ray = _ray()
    started = _ray_init(ray, config)
    pending: list[Any] = []
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_call)
        fn_ref = ray.put(fn)
        index = {}
        for i, item in enumerate(items):
            ref = task.remote(fn_ref, item)
            index[ref] = i
            pending.append(ref)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield index[ref], ray.get(ref)
    finally:
        unwinding = sys.exc_info()[0] is not None  # Ctrl-C, a failed job or an abandoned generator
        for ref in pending:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        if started:
            # While a Ctrl-C or a job's error unwinds, a failing shutdown must not replace it.
            with contextlib.suppress(Exception) if unwinding else contextlib.nullcontext():
                ray.shutdown()


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """``--backend`` and ``--ray-address`` (`BackendConfig`'s fields) on an ``argparse`` parser."""
    _flags().add_to(parser)


def backend_from_args(args: argparse.Namespace, *, workers: int) -> BackendConfig:
    """The `BackendConfig` of parsed ``--backend``/``--ray-address`` (`add_backend_arguments`);
    raises `BackendError` for a bad combination."""
    try:
        return _flags().build(args, workers=workers)
    except BackendError as exc:
        raise BackendError(_flags().explain(str(exc))) from None


@cache
def _flags() -> ConfigFlags[BackendConfig]:
    return ConfigFlags(
        BackendConfig, ("kind", "ray_address"), rename={"kind": "--backend"},
        metavars={"ray_address": "ADDR"}, notes={"ray_address": "docs/scale_out.md"},
    )  # fmt: skip
