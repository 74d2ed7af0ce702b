"""What a command says and reads: :func:`say`, a note to the user that cannot fail a job whose
output is gone, :func:`int_at_least`, an argparse ``type`` that names a wrong value, and
:data:`STOP_SIGNALS`, the signals that ask a long job to stop."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Callable
from typing import TextIO

# Ctrl-C, a scheduler's or `kill`'s SIGTERM, and SIGHUP: the terminal or ssh session the job was
# started from closed (not on Windows)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, *((signal.SIGHUP,) if hasattr(signal, "SIGHUP") else ()))


def say(text: str, stream: TextIO | None = None) -> None:
    """Print ``text`` (to stdout by default) where a closed or broken stream is no error.

    ``dualarm-train ... | tee log`` and a Ctrl-C that ends ``tee`` too leave the job writing into a
    closed pipe; a job that is saving its work must not die of telling so. After one failed write
    the stream is pointed at ``os.devnull``, so that later prints and the flush at exit do not fail.
    """
    stream = sys.stdout if stream is None else stream
    try:
        print(text, file=stream, flush=True)
    except (OSError, ValueError):  # EPIPE, EIO (a hung-up terminal), or a closed file object
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, stream.fileno())
            os.close(devnull)
        except (OSError, ValueError):
            pass


def int_at_least(low: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer >= ``low``, else an argument error that names the value."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {value}")
        return value

    return parse
