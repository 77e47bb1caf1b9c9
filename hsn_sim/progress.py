"""Progress bars for long work: on stderr, so stdout stays clean for JSON and tables, and shown also
when stderr is not a terminal (a log file, a CI job), where they update every 10 s instead of
flooding it."""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress(iterable=None, **kwargs) -> tqdm:
    """A tqdm bar on stderr (any tqdm keyword argument: ``total``, ``desc``, ``unit`` ...)."""
    terminal = sys.stderr.isatty()
    kwargs.setdefault("mininterval", 0.5 if terminal else 10.0)
    return tqdm(iterable, file=sys.stderr, dynamic_ncols=terminal, **kwargs)


def notice(text: str) -> None:
    """A line for the user that is not the command's output."""
    print(text, file=sys.stderr)
