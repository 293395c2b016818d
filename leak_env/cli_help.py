"""The help formatter of every command line of the project."""

from __future__ import annotations

import argparse


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Descriptions as written (they hold examples and tables), every option's default shown once.

    An option whose help already says its default (``"grid rows (default: the config file's,
    else 3)"``, whose argparse default is None) gets no ``(default: None)`` after it.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        # The hook ArgumentDefaultsHelpFormatter itself overrides to append the default.
        if action.help and "default:" in action.help.lower():
            return action.help
        return super()._get_help_string(action)
