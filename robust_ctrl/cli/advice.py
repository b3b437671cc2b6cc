"""The library's advice in the command line's words.

A library message advises in Python: ``locked_joints=['a', 'b']``,
``fixed_base=True``, ``RobotModel.with_armature``. On the command line the
same advice is an option: ``--locked-joints a b``, ``--fixed-base``,
``--armature``. One table per command, :func:`option_table`, maps each
library name to the option that does its work: the parser gives most of it
(an option's ``dest`` is the parameter it sets), :data:`PARAMETERS` and
:data:`METHODS` the names that differ. :func:`in_cli_terms` rewrites a
message with it; raised from Python, the library's messages keep their
names.
"""

from __future__ import annotations

import argparse
import ast
import re
from dataclasses import dataclass
from typing import Literal

#: Library parameters whose option is not their dashed name.
PARAMETERS = {
    "uncertainty_sign": "--sign",
    "uncertainty_level": "--level",
    "payload_mass": "--payload",
    "position_noise": "--noise",
    "timeout": "--scheduler-timeout",
    "package_dirs": "--package-dir",
    # a library check names the laws as the command does, with or without it
    "controllers": "--controllers",
}
#: Library methods whose work an option does, by the method's name.
METHODS = {"with_armature": "--armature"}
#: A library hint that names its option itself, ``overwrite=True
#: (--overwrite)``: the command line keeps the option only.
_NAMED_HINT = re.compile(r"\b[a-z_]\w*=\S* \((--[^()]+)\)")
#: ``name=value``: a value is a bracketed list or runs to a space, a comma,
#: a semicolon or a closing parenthesis (possibly empty: ``armature=``).
_KEYWORD = re.compile(r"(?<![\w.-])([a-z_]\w*)=(\[[^\]]*\]|[^\s,;)]*)")
#: A method, bare or qualified by its class: ``RobotModel.with_armature``.
_METHOD = re.compile(r"(?<![\w.])(?:[A-Z]\w*\.)?([a-z_]\w*)(?:\(\))?(?![\w=(])")
#: A bracketed list (advice's own values: kept) or a quoted span outside
#: one: a value the user gave, such as a path, which is never advice, so
#: that './with_armature.urdf' keeps its name.
_SPANS = re.compile(r"\[[^\]]*\]|'[^']*'|\"[^\"]*\"")
#: The same option twice in a row once rewritten (``--armature or
#: --armature``): said once.
_TWICE = re.compile(r"(--[\w-]+)(?:,? or |, )\1(?![\w-])")


@dataclass(frozen=True)
class Option:
    """The option that sets a library name, and what it takes.

    Attributes:
        flag: The option, e.g. ``"--locked-joints"`` (a positional's
            metavar, e.g. ``"PATH"``).
        takes: ``"nothing"`` (a switch), ``"values"`` (several, or
            repeated) or ``"value"`` (one).
    """

    flag: str
    takes: Literal["nothing", "values", "value"]


def _takes(action: argparse.Action) -> Literal["nothing", "values", "value"]:
    if action.nargs == 0:
        return "nothing"
    if action.nargs in ("+", "*") or isinstance(action, argparse._AppendAction):
        return "values"
    return "value"


def option_table(parser: argparse.ArgumentParser) -> dict[str, Option]:
    """Library name -> the option of ``parser`` that does its work.

    Args:
        parser: A command's parser.

    Returns:
        Each option's ``dest``, and the names of :data:`PARAMETERS` and
        :data:`METHODS`.
    """
    table: dict[str, Option] = {}
    for action in parser._actions:  # argparse offers no public list
        if action.option_strings:
            table[action.dest] = Option(action.option_strings[-1], _takes(action))
        elif action.dest != "help":
            table[action.dest] = Option(str(action.metavar or action.dest), "value")
    for name, flag in (PARAMETERS | METHODS).items():
        found = parser._option_string_actions.get(flag)
        table[name] = Option(flag, "value" if found is None else _takes(found))
    return table


def _items(value: str) -> list[str] | None:
    """A Python list literal's items as words, or None if it is none."""
    try:
        items = ast.literal_eval(value)
    except (ValueError, SyntaxError):
        inner = value[1:-1].strip()
        return [inner] if inner else None
    if not isinstance(items, list | tuple):
        return None
    # ``[...]``: "the joints", as the option's usage says it
    return ["..." if item is Ellipsis else str(item) for item in items]


def _as_option(option: Option, value: str) -> str | None:
    """``name=value`` as the option says it, or None if it cannot."""
    if option.takes == "nothing":
        return option.flag if value in ("", "True") else None
    if not value:
        return option.flag
    if value.startswith("["):
        items = _items(value)
        if items is None:
            return None
        if option.takes == "values":
            return " ".join([option.flag, *items])
        return f"{option.flag} '[{' '.join(items)}]'"
    try:
        word = ast.literal_eval(value)
    except (ValueError, SyntaxError):
        word = value
    return f"{option.flag} {word}"


def in_cli_terms(message: str, table: dict[str, Option]) -> str:
    """``message`` with its Python advice said as the command's options.

    ``fixed_base=True`` becomes ``--fixed-base``, ``locked_joints=['a',
    'b']`` ``--locked-joints a b``, ``RobotModel.with_armature``
    ``--armature``, ``overwrite=True (--overwrite)`` ``--overwrite``, a
    parameter of :data:`PARAMETERS` named bare (``package_dirs``) its
    option; a name the table lacks is left as it is.

    Args:
        message: A library error's or warning's text.
        table: The command's :func:`option_table`.
    """
    quoted: list[str] = []

    def hold(found: re.Match[str]) -> str:
        if found.group(0).startswith("["):
            return found.group(0)
        quoted.append(found.group(0))
        # NUL and a count: no pattern here matches it
        return f"\0{len(quoted) - 1}\0"

    text = _NAMED_HINT.sub(r"\1", _SPANS.sub(hold, message))

    def keyword(found: re.Match[str]) -> str:
        option = table.get(found.group(1))
        said = None if option is None else _as_option(option, found.group(2))
        return found.group(0) if said is None else said

    def method(found: re.Match[str]) -> str:
        name = found.group(1)
        if name in METHODS:
            return METHODS[name]
        # a parameter named bare ("each folder of package_dirs"): only the
        # names with an underscore, which no English word has
        if name in PARAMETERS and "_" in name:
            return PARAMETERS[name]
        return found.group(0)

    text = _TWICE.sub(r"\1", _METHOD.sub(method, _KEYWORD.sub(keyword, text)))
    return re.sub(r"\0(\d+)\0", lambda found: quoted[int(found.group(1))], text)
