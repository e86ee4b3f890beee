"""What every ``carnav`` subcommand shares: options from dataclasses, and input errors.

A subcommand declares its options as a frozen dataclass whose field docstrings are the
``--help`` texts (STYLE §15). :func:`add_dataclass_arguments` adds one ``--field-name``
option per field and :func:`dataclass_from_args` builds the dataclass from the options
given (the others keep the dataclass defaults), so ``__post_init__`` validates command
lines, Python calls and TOML files alike. ``cli_field(default, **argparse_kw)`` passes
extra argparse settings (``nargs``, ``action="append"``, ``metavar``) for one field.

Bad input raises :class:`UsageError`; ``carnav`` prints it as one line,
``carnav <sub>: error: …``, and exits with status 2 (``--debug`` shows the traceback).
:func:`user_input` turns the ``ValueError`` and ``OSError`` raised while a subcommand
reads its input (names, files, settings) into that error.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import textwrap
import types
import typing
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any


class UsageError(Exception):
    """Bad command-line input: printed as ``carnav <sub>: error: <message>``, exit status 2."""


@contextmanager
def user_input() -> Iterator[None]:
    """Report a ``ValueError`` or ``OSError`` raised inside the block as a :class:`UsageError`."""
    try:
        yield
    except (ValueError, OSError) as exc:
        raise UsageError(str(exc)) from exc


def existing_file(path: str | Path, flag: str) -> Path:
    """``path`` as a ``Path`` if it is a file.

    Raises:
        UsageError: naming the flag and the value otherwise.
    """
    p = Path(path)
    if not p.is_file():
        what = "is a folder, not a file" if p.is_dir() else "no such file"
        raise UsageError(f"{flag} {str(path)!r}: {what}")
    return p


def writable_path(path: str | Path, flag: str) -> Path:
    """``path`` as a ``Path`` if its folder exists (the file is written later).

    Raises:
        UsageError: naming the flag and the value otherwise.
    """
    p = Path(path)
    if not p.parent.is_dir():
        raise UsageError(f"{flag} {str(path)!r}: the folder {str(p.parent)!r} does not exist")
    return p


def parse_key_values(pairs: Sequence[str], flag: str) -> dict[str, Any]:
    """Parse ``KEY=VALUE`` pairs, reading values as JSON where possible.

    Raises:
        UsageError: for a pair without ``=``.
    """
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise UsageError(f"{flag} {pair!r}: expected KEY=VALUE, e.g. difficulty=0.8")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


# --------------------------------------------------------------------- dataclass CLIs
def cli_field(default: Any, **argparse_kw: Any) -> Any:
    """A dataclass field with extra ``add_argument`` settings (e.g. ``nargs="*"``)."""
    return dataclasses.field(default=default, metadata={"argparse": argparse_kw})


def field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings (the string literal under each field) of a dataclass."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body  # type: ignore[attr-defined]
        for node, nxt in zip(body, body[1:], strict=False):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def _parse_optional_bool(text: str) -> bool | None:
    table = {"auto": None, "none": None, "yes": True, "true": True, "no": False, "false": False}
    if text.lower() not in table:
        raise argparse.ArgumentTypeError(f"expected auto, yes or no, got {text!r}")
    return table[text.lower()]


_SCALARS = (int, float, str, Path)


def add_dataclass_arguments(
    parser: argparse.ArgumentParser, cls: type, title: str | None = None
) -> None:
    """Add one ``--field-name`` option per dataclass field, its docstring as the help.

    Supported field types: ``int``, ``float``, ``str``, ``Path`` and each of them
    ``| None``; ``bool`` (``--x/--no-x``); ``bool | None`` (``auto|yes|no``);
    ``Literal[...]`` and ``Literal[...] | None`` (choices); ``tuple[X, ...]`` (one or more
    values, or what the field's ``cli_field`` settings say). Defaults are
    ``argparse.SUPPRESS`` so :func:`dataclass_from_args` keeps the dataclass defaults for
    options not given.

    Args:
        parser: The (sub)command's parser.
        cls: The options dataclass.
        title: Title of the argument group (none: the parser's own options).
    """
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    group = parser.add_argument_group(title) if title else parser
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        default = f.default if f.default is not dataclasses.MISSING else None
        shown = list(default) if isinstance(default, tuple) else default
        helptext = f"{docs.get(f.name, '')} (default: {shown!r})".strip()
        flag = "--" + f.name.replace("_", "-")
        kw: dict[str, Any] = {"dest": f.name, "default": argparse.SUPPRESS, "help": helptext}
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        optional = origin in (typing.Union, types.UnionType) and type(None) in args
        if optional:
            (tp,) = [a for a in args if a is not type(None)]
            origin, args = typing.get_origin(tp), typing.get_args(tp)
        if tp is bool and optional:
            kw.update(type=_parse_optional_bool, metavar="auto|yes|no")
        elif tp is bool:
            kw.update(action=argparse.BooleanOptionalAction)
        elif origin is typing.Literal:
            kw.update(choices=list(args))
        elif origin is tuple and args[0] in _SCALARS:
            kw.update(type=args[0], nargs="+")
        elif tp in _SCALARS:
            kw.update(type=tp)
        else:  # pragma: no cover - a programming error caught by the tests
            raise TypeError(f"{cls.__name__}.{f.name}: unsupported CLI type {tp!r}")
        kw.update(f.metadata.get("argparse", {}))
        if kw.get("action") == "append":
            kw.pop("nargs", None)
        group.add_argument(flag, **kw)


def dataclass_from_args(cls: type, args: argparse.Namespace) -> Any:
    """Build ``cls`` from the options :func:`add_dataclass_arguments` added (given ones only).

    Raises:
        ValueError: from the dataclass's own checks.
    """
    kw = {}
    for f in dataclasses.fields(cls):
        if hasattr(args, f.name):
            value = getattr(args, f.name)
            kw[f.name] = tuple(value) if isinstance(value, list) else value
    return cls(**kw)


def options_from_args(cls: type, args: argparse.Namespace) -> Any:
    """:func:`dataclass_from_args`, a bad setting reported as a :class:`UsageError`."""
    with user_input():
        return dataclass_from_args(cls, args)


__all__ = [
    "UsageError",
    "add_dataclass_arguments",
    "cli_field",
    "dataclass_from_args",
    "existing_file",
    "field_docs",
    "options_from_args",
    "parse_key_values",
    "user_input",
    "writable_path",
]
