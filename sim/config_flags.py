"""Command-line flags derived from a frozen config dataclass, and the dataclass back from them.

A field becomes one ``argparse`` option:

- name: the field's, ``-`` for ``_``, with a unit suffix (``_mm``, ``_m``, ``_s``, ``_n``,
  ``_n2``) dropped into the metavar (``tolerance_mm`` → ``--tolerance MM``); ``_hz`` stays in the
  name (``--policy-hz``). A ``rename`` gives another name (``data_dir`` → ``--data``).
- type: from the annotation: ``int``, ``float``, ``str``, ``Path``; a ``Literal`` gives choices;
  ``float | Literal["word"]`` takes the word or a number;
  ``tuple[T, ...]`` (or a fixed ``tuple[T, T]``) a comma-separated list; ``X | None`` takes X.
  ``bool``: ``--flag`` when the default is False, ``--no-flag`` when it is True, both
  (``BooleanOptionalAction``) for ``bool | None``.
- default: the field's (or ``None`` for every flag of an ``optional`` set, whose `values` then
  holds only the flags given: overrides of another object's settings).
- help: the first sentence of the attribute docstring under the field (read from the class
  source with ``ast``), plus the default.

No flag checks a range: `ConfigFlags.build` constructs the dataclass, whose ``__post_init__`` is
the one validation, and `ConfigFlags.explain` names the flags in its message.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import re
import textwrap
import types
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Generic, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

__all__ = [
    "UNIT_SUFFIXES",
    "ConfigFlags",
    "comma_list",
    "field_docs",
    "first_sentence",
    "flag_name",
]

C = TypeVar("C")

UNIT_SUFFIXES: tuple[str, ...] = ("_mm", "_n2", "_n", "_m", "_s")
"""Field-name unit suffixes that go into the metavar instead of the flag name."""


_DOCS: dict[type, dict[str, str]] = {}
"""`field_docs` by class (each class source parsed once)."""


def field_docs(cls: type) -> Mapping[str, str]:
    """The attribute docstring under each field of dataclass ``cls`` (inherited ones too),
    whitespace collapsed; fields without one are absent."""
    if cls in _DOCS:
        return _DOCS[cls]
    docs = _DOCS[cls] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            source = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        node = ast.parse(source).body[0]
        assert isinstance(node, ast.ClassDef)
        for stmt, after in zip(node.body, node.body[1:], strict=False):
            if (
                isinstance(stmt, ast.AnnAssign)
                and isinstance(stmt.target, ast.Name)
                and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)
            ):
                docs[stmt.target.id] = " ".join(after.value.value.split())
    return docs


def first_sentence(doc: str) -> str:
    """A field docstring's help text: its first sentence, without rST literal and role marks."""
    first = re.split(r"(?<=\.)\s+(?=[A-Z])", doc, maxsplit=1)[0]
    return re.sub(r"(?::\w+:)?`+([^`]*)`+", r"\1", first)


def flag_name(field: str) -> tuple[str, str | None]:
    """``("--flag", unit metavar or None)`` of a field name (``push_var_n2`` → ``--push-var``,
    ``"N2"``)."""
    for suffix in UNIT_SUFFIXES:
        if field.endswith(suffix) and len(field) > len(suffix):
            return "--" + field[: -len(suffix)].replace("_", "-"), suffix[1:].upper()
    return "--" + field.replace("_", "-"), None


def _strip_none(annotation: Any) -> tuple[Any, bool]:
    """(the annotation without ``None``, whether ``None`` was allowed)."""
    if get_origin(annotation) in (Union, types.UnionType):
        args = [a for a in get_args(annotation) if a is not type(None)]
        nullable = len(args) < len(get_args(annotation))
        return (args[0] if len(args) == 1 else Union[tuple(args)]), nullable  # noqa: UP007
    return annotation, False


def _literal_values(annotation: Any) -> tuple[Any, ...] | None:
    """The values of a (possibly nested) ``Literal``, else None."""
    if get_origin(annotation) is not Literal:
        return None
    values: list[Any] = []
    for arg in get_args(annotation):
        nested = _literal_values(arg)
        values.extend(nested if nested is not None else (arg,))
    return tuple(values)


def _scalar(annotation: Any, field: str) -> tuple[Callable[[str], Any], tuple[Any, ...] | None]:
    """(argparse type, choices) of a scalar annotation."""
    choices = _literal_values(annotation)
    if choices is not None:
        return type(choices[0]), choices
    if annotation in (int, float, str, Path):
        return annotation, None
    if get_origin(annotation) in (Union, types.UnionType):
        return _word_or_number(annotation, field), None
    kinds = "int, float, str, Path, bool, Literal or tuple"
    raise TypeError(f"{field}: expected {kinds}, got {annotation}")


def _word_or_number(annotation: Any, field: str) -> Callable[[str], Any]:
    """The argparse type of ``float | Literal["word", ...]`` (or ``int | ...``): a listed word,
    else a number."""
    members = get_args(annotation)
    words = [v for m in members if (lit := _literal_values(m)) is not None for v in lit]
    numbers = [m for m in members if m in (int, float)]
    if len(numbers) != 1 or len(words) + 1 != len(members):
        raise TypeError(f"{field}: expected a number type or Literal words, got {annotation}")
    number = numbers[0]

    def parse(text: str) -> Any:
        if text in words:
            return text
        try:
            return number(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a {number.__name__} or one of {', '.join(map(str, words))}, got {text!r}"
            ) from None

    parse.__name__ = f"{number.__name__} or {'/'.join(map(str, words))}"
    return parse


def comma_list(
    item: Callable[[str], Any], choices: tuple[Any, ...] | None, length: int | None
) -> Callable[[str], tuple[Any, ...]]:
    """An argparse type reading ``a,b,c`` into a tuple of ``item`` values."""

    def parse(text: str) -> tuple[Any, ...]:
        try:
            values = tuple(item(s.strip()) for s in text.split(",") if s.strip())
        except ValueError:
            values = ()
        bad = choices is not None and any(v not in choices for v in values)
        if bad or not values or (length is not None and len(values) != length):
            what = f"subset of {','.join(map(str, choices))}" if choices else "list"
            count = f"{length} " if length is not None else ""
            raise argparse.ArgumentTypeError(
                f"expected a comma-separated {count}{what}, got {text!r}"
            )
        return values

    return parse


def _show(value: Any) -> str:
    return ",".join(map(str, value)) if isinstance(value, tuple) else str(value)


@dataclasses.dataclass(frozen=True)
class _Flag:
    field: str
    flag: str
    dest: str
    invert: bool
    """``--no-x`` of a field whose default is True: the parsed flag is the field's negation."""
    kwargs: dict[str, Any]


class ConfigFlags(Generic[C]):
    """The flags of some fields of dataclass ``cls``.

    ``fields``: the fields exposed, in help order. ``rename``: field → flag name where it is not
    the derived one. ``notes``: field → text appended to the help (CLI-only meaning, e.g. what
    0 means). ``metavars``: field → metavar. ``optional``: every flag defaults to None and
    `values` holds the given ones only.
    """

    def __init__(
        self,
        cls: type[C],
        fields: Sequence[str],
        *,
        rename: Mapping[str, str] | None = None,
        notes: Mapping[str, str] | None = None,
        metavars: Mapping[str, str] | None = None,
        optional: bool = False,
    ) -> None:
        self.cls = cls
        self.optional = optional
        hints = get_type_hints(cls)
        by_name = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        docs = field_docs(cls)
        unknown = [f for f in (*fields, *(rename or {}), *(notes or {})) if f not in by_name]
        if unknown:
            raise TypeError(f"{cls.__name__}: expected fields of it, got {unknown}")
        self.flags: dict[str, _Flag] = {}
        for name in fields:
            if name not in docs:
                raise TypeError(f"{cls.__name__}.{name}: expected a docstring under the field")
            self.flags[name] = self._flag(
                by_name[name], hints[name], docs[name], (rename or {}).get(name),
                (notes or {}).get(name), (metavars or {}).get(name),
            )  # fmt: skip

    def _flag(
        self,
        field: dataclasses.Field[Any],
        annotation: Any,
        doc: str,
        rename: str | None,
        note: str | None,
        metavar: str | None,
    ) -> _Flag:
        flag, unit = flag_name(field.name)
        flag = rename or flag
        if field.default is not dataclasses.MISSING:
            default = field.default
        elif field.default_factory is not dataclasses.MISSING:
            default = field.default_factory()
        else:
            default = None
        inner, nullable = _strip_none(annotation)
        kwargs: dict[str, Any] = {}
        invert = False
        if inner is bool:
            if nullable or self.optional:
                kwargs["action"] = argparse.BooleanOptionalAction
            elif default:
                flag, invert = "--no-" + flag.removeprefix("--"), True
                kwargs["action"] = "store_true"
            else:
                kwargs["action"] = "store_true"
            shown = None
        elif get_origin(inner) is tuple:
            args = get_args(inner)
            variadic = len(args) == 2 and args[1] is Ellipsis
            item, choices = _scalar(args[0], field.name)
            kwargs["type"] = comma_list(item, choices, None if variadic else len(args))
            fixed = ",".join("ABCD"[: len(args)])
            kwargs["metavar"] = metavar or ("A,B,..." if variadic else fixed)
            listed = f", a subset of {','.join(map(str, choices))}" if choices else ""
            note = f"comma-separated{listed}" + (f"; {note}" if note else "")
            shown = default
        else:
            kwargs["type"], choices = _scalar(inner, field.name)
            if choices is not None:
                kwargs["choices"] = choices
            elif metavar or unit:
                kwargs["metavar"] = metavar or unit
            shown = default
        text = ("Disable (default on): " if invert else "") + first_sentence(doc)
        text += f" ({note})" if note else ""
        if shown is not None and not self.optional:
            text += f" (default: {_show(shown)})"
        kwargs["help"] = text.replace("%", "%%")
        if not self.optional:
            kwargs["default"] = False if invert else default
        dest = flag.removeprefix("--").replace("-", "_")
        return _Flag(field=field.name, flag=flag, dest=dest, invert=invert, kwargs=kwargs)

    def add_to(self, parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
        """Add one option per exposed field to ``parser``."""
        for f in self.flags.values():
            parser.add_argument(f.flag, dest=f.dest, **f.kwargs)

    def values(self, args: argparse.Namespace) -> dict[str, Any]:
        """Field → parsed value (an ``optional`` set: the flags given only)."""
        out: dict[str, Any] = {}
        for f in self.flags.values():
            value = getattr(args, f.dest)
            if self.optional and value is None:
                continue
            out[f.field] = (not value) if f.invert else value
        return out

    def build(self, args: argparse.Namespace, **extra: Any) -> C:
        """The dataclass of the parsed flags and ``extra`` fields (its ``__post_init__``
        validates them; a bad value raises its error)."""
        return self.cls(**(self.values(args) | extra))

    def explain(self, message: str) -> str:
        """``message`` (the dataclass's error) with its field names replaced by their flags."""
        if not self.flags:
            return message
        names = "|".join(re.escape(n) for n in sorted(self.flags, key=len, reverse=True))
        pattern = rf"(?<![-\w])({names})(?![-\w])"
        return re.sub(pattern, lambda m: self.flags[m.group(1)].flag, message)
