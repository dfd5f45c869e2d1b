"""How every command line of the package prints ``--help``: plain text, defaults said."""

from __future__ import annotations

import argparse

__all__ = ["PlainHelpFormatter", "plain"]


class PlainHelpFormatter(argparse.RawDescriptionHelpFormatter):
    """``--help`` as plain text: every option's default said (appended where its help
    does not say it already)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (
            action.option_strings
            and "default" not in text
            and default not in (None, False, [], argparse.SUPPRESS)
        ):
            text += " (default: %(default)s)"
        return text


def plain(text: str) -> str:
    """Text of a docstring as ``--help`` prints it: without RST's double backticks.

    >>> plain("``python -m cosim list``")
    'python -m cosim list'
    """
    return text.replace("``", "")
