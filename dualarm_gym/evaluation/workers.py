"""Worker processes that end with the job that started them.

A ``concurrent.futures.ProcessPoolExecutor`` alone has two ways to leave processes behind or to
stall: when its main process is killed (SIGKILL, or SIGTERM with Python's default action), its
workers wait on their task queue forever, since with ``fork`` each of them holds that queue's
write end open itself; and on Ctrl-C its ``with`` block waits for every queued task to finish.
:func:`worker_pool` fixes both: each worker watches its parent and exits when it is gone, and an
exception in the block (KeyboardInterrupt, or the SystemExit that a SIGTERM becomes while the pool
runs) cancels what has not started and kills the workers at once. Whatever the tasks wrote
atomically before that is kept.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

from dualarm_gym.console import say

WATCH_SECONDS = 0.5  # how often a worker checks that its parent is still there [s]


def _watch_parent(parent_pid: int, start_method: str) -> None:
    """Worker initializer: ignore the stop signals (the main process stops the pool itself) and
    exit as soon as the process that made this worker has ended."""
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_IGN)
    # fork and spawn workers are children of the main process; forkserver ones are children of
    # the fork server, which exits when the main process does.
    watched = os.getppid() if start_method == "forkserver" else parent_pid

    def watch() -> None:
        while os.getppid() == watched:
            time.sleep(WATCH_SECONDS)
        os._exit(1)  # nothing to clean up: results are written atomically or not at all

    threading.Thread(target=watch, name="watch-parent", daemon=True).start()


class _Stop(SystemExit):
    """A stop signal received while the pool ran; exits with 128 + the signal number."""

    def __init__(self, signum: int):
        super().__init__(128 + signum)
        self.signum = signum


@contextmanager
def _sigterm_raises() -> Iterator[None]:
    """While the block runs in the main thread with SIGTERM's default action, SIGTERM raises
    :class:`_Stop` (so that cleanup runs) instead of ending the process on the spot."""
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
    ):
        yield
        return

    def handler(signum, frame):
        raise _Stop(signum)

    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


@contextmanager
def worker_pool(n_workers: int, stopped_note: str = "") -> Iterator[concurrent.futures.ProcessPoolExecutor]:
    """A ``ProcessPoolExecutor`` of ``n_workers`` that never outlives its main process.

    Args:
        n_workers: worker processes.
        stopped_note: printed to stderr after a Ctrl-C or SIGTERM stopped the pool (what was kept,
            how to go on).

    Raises:
        SystemExit: with status 128 + 15 when SIGTERM arrived while the pool ran; other exceptions
            of the block (KeyboardInterrupt included) pass through, after the workers are stopped.
    """
    context = multiprocessing.get_context()
    pool = concurrent.futures.ProcessPoolExecutor(
        n_workers,
        mp_context=context,
        initializer=_watch_parent,
        initargs=(os.getpid(), context.get_start_method()),
    )
    with _sigterm_raises():
        try:
            yield pool
        except BaseException as e:
            workers = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for w in workers:  # their running tasks would otherwise be waited for at exit
                w.kill()
            for w in workers:
                w.join(timeout=10)
            if isinstance(e, (KeyboardInterrupt, _Stop)):
                name = signal.Signals(e.signum).name if isinstance(e, _Stop) else "Ctrl-C"
                say(f"\n{name}: stopped the workers. {stopped_note}".rstrip(), sys.stderr)
            raise
        pool.shutdown(wait=True)
