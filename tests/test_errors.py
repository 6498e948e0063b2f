"""Every named error of a package subclasses the package's root, so callers (the server's HTTP
mapping, the CLIs) can catch a few bases instead of a list of leaves."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import learning
import server
import sim
from learning.errors import LearningError
from server.errors import HTTP_STATUS, ServerError
from sim.errors import SimError


def named_errors(package: object, *, skip: tuple[str, ...] = ()) -> list[type[BaseException]]:
    found = []
    path = package.__path__  # type: ignore[attr-defined]
    for info in pkgutil.walk_packages(path, prefix=f"{package.__name__}."):  # type: ignore[attr-defined]
        if info.name.startswith(skip):
            continue
        module = importlib.import_module(info.name)
        for _, obj in inspect.getmembers(module, inspect.isclass):
            if issubclass(obj, BaseException) and obj.__module__ == info.name:
                found.append(obj)
    return found


@pytest.mark.parametrize(
    ("package", "root", "skip"),
    [(sim, SimError, ()), (learning, LearningError, ()), (server, ServerError, ("server.study",))],
)
def test_every_named_error_has_the_package_root(
    package: object, root: type[Exception], skip: tuple[str, ...]
) -> None:
    errors = named_errors(package, skip=skip)
    assert len(errors) >= 3  # the walk found the package's errors
    wrong = sorted(f"{e.__module__}.{e.__qualname__}" for e in errors if not issubclass(e, root))
    assert wrong == []


def test_request_errors_map_to_one_status_each() -> None:
    from server.catalog import NotFoundError, UnsafePathError
    from server.frames import InvalidCommandError, NotDriverError, SessionStateError
    from server.jobs import JobNotFoundError

    def status(error: type[Exception]) -> list[int]:
        return [code for base, code in HTTP_STATUS.items() if issubclass(error, base)]

    assert status(InvalidCommandError) == [422]
    assert status(NotDriverError) == [403]
    assert status(NotFoundError) == status(JobNotFoundError) == [404]
    assert status(SessionStateError) == status(UnsafePathError) == [409]
