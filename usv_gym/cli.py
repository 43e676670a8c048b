"""Command-line helpers shared by ``train.py`` and ``evaluate.py``: every user-input error is one line on
stderr (``prog: error: ...``) and exit status 2, never a usage block or a traceback."""

from __future__ import annotations

import argparse

__all__ = ["OneLineArgumentParser", "UsageError", "one_line"]


def one_line(message: object) -> str:
    """``message`` with its whitespace (newlines included) collapsed, so an error stays on one line."""
    return " ".join(str(message).split())


class UsageError(Exception):
    """Bad user input found after argument parsing (unknown name, missing or corrupt file, bad value);
    the CLI prints ``prog: error: <message>`` and exits with status 2."""


class OneLineArgumentParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are ``prog: error: message`` (one line, status 2) without the usage block."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")
