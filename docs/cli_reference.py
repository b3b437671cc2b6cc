"""The ``robust-ctrl`` parser as the docs' command line reference reads it.

sphinx-argparse reads every help text as reStructuredText, but the texts
are plain text, written for a terminal: ``max |e|`` would be read as a
substitution, ``smc_sgn`` as a link target, ``*`` as emphasis. The parser
given here is the real one (:func:`robust_ctrl.cli.main.top_level_parser`)
with those characters escaped in its texts, so that the page shows them
as ``--help`` does.
"""

from __future__ import annotations

import argparse
import re

from robust_ctrl.cli.main import top_level_parser

#: The characters reStructuredText reads as inline markup.
_MARKUP = re.compile(r"([\\*`|_])")


def _as_text(text: str | None) -> str | None:
    return None if text is None else _MARKUP.sub(r"\\\1", text)


def _escape(parser: argparse.ArgumentParser, seen: set[int]) -> None:
    """Escape ``parser``'s texts, and its commands', once each.

    A parent's options are shared by the parsers built on it, so each
    action is escaped once (``seen``).
    """
    parser.description = _as_text(parser.description)
    parser.epilog = _as_text(parser.epilog)
    for action in parser._actions:  # argparse offers no public list
        if id(action) in seen:
            continue
        seen.add(id(action))
        if isinstance(action.help, str):
            action.help = _as_text(action.help)
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                choice.help = _as_text(choice.help)
            for command in action.choices.values():
                _escape(command, seen)


def parser() -> argparse.ArgumentParser:
    """``robust-ctrl``'s parser, its texts escaped for reStructuredText."""
    top = top_level_parser()
    _escape(top, set())
    return top
