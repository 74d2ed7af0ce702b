"""What a command says and reads: :func:`say`, a note to the user that cannot fail a job whose
output is gone, :func:`int_at_least`, an argparse ``type`` that names a wrong value,
:data:`STOP_SIGNALS`, the signals that ask a long job to stop, and :func:`stop_signals_recorded`,
which records them for the job to act on at a safe point."""

from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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


@dataclasses.dataclass
class StopRequest:
    """The first stop signal received (``None``: none yet), set by :func:`stop_signals_recorded`;
    ``noted``: the job has told the user it is stopping (it says so once)."""

    signum: int | None = None
    noted: bool = False


@contextmanager
def stop_signals_recorded(only_defaults: bool = False) -> Iterator[StopRequest]:
    """While the block runs in the main thread, the first stop signal is only recorded in the
    request it yields; the job checks it where it is safe to stop. A second one acts as before (its
    previous handler, raised again), so that a stuck job can still be stopped.

    The handler neither prints nor raises: a print landing inside another print to the same stream
    raises ``RuntimeError: reentrant call``, and an exception can land just after the main thread
    took a lock (a future's condition) that another thread then waits for forever.

    Args:
        only_defaults: take only the signals with Python's default action, leaving a caller's own
            handler (a training run's checkpoint on SIGTERM) its signal. A signal the process was
            started to ignore (``nohup``: SIGHUP) stays ignored either way.
    """
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():  # signals reach the main thread
        yield request
        return
    defaults = (signal.SIG_DFL, signal.default_int_handler)
    previous = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    previous = {
        s: h
        for s, h in previous.items()
        if (any(h is d for d in defaults) if only_defaults else h is not signal.SIG_IGN)
    }

    def handler(signum, frame):
        if request.signum is None:
            request.signum = signum
            return
        signal.signal(signum, previous[signum])
        signal.raise_signal(signum)

    for s in previous:
        signal.signal(s, handler)
    try:
        yield request
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
