"""Worker processes that end with the job that started them, and stop at a signal without a hang.

A ``concurrent.futures.ProcessPoolExecutor`` alone has three ways to leave processes behind or to
stall: when its main process is killed (SIGKILL, or SIGTERM with Python's default action), its
workers wait on their task queue forever, since with ``fork`` each of them holds that queue's
write end open itself; on Ctrl-C its ``with`` block waits for every queued task to finish; and an
exception raised by a signal handler can land in the main thread just after it took one of the
pool's locks (a future's condition, entered but not yet in its ``with`` block), so that the
pool's manager thread waits for that lock forever and the process never exits.
:func:`worker_pool` fixes the three: each worker watches its parent and exits when it is gone; a
stop signal (SIGINT, SIGTERM, SIGHUP) only records itself, and :meth:`WorkerPool.imap_unordered`
raises it at its next poll, where no lock is held; and any exception in the block cancels what has
not started and kills the workers at once. Whatever the tasks wrote atomically before that is kept.
Should a lock still be left taken (by a caller's own handler), a stopped pool whose manager thread
has not ended within :data:`MANAGER_SECONDS` exits the process rather than wait for it at exit.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any

from dualarm_gym.console import STOP_SIGNALS, StopRequest, say, stop_signals_recorded

WATCH_SECONDS = 0.5  # how often a worker checks that its parent is still there [s]
POLL_SECONDS = 0.2  # how often the main process looks for a stop signal while it waits [s]
MANAGER_SECONDS = 5.0  # how long a stopped pool's manager thread may take to end [s]


def _watch_parent(parent_pid: int, start_method: str) -> None:
    """Worker initializer: ignore the stop signals (the main process stops the pool itself) and
    exit as soon as the process that made this worker has ended."""
    for signum in STOP_SIGNALS:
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


def _stop_error(signum: int) -> BaseException:
    """What a stop signal becomes: Ctrl-C the ``KeyboardInterrupt`` Python users expect."""
    return KeyboardInterrupt() if signum == signal.SIGINT else _Stop(signum)


class WorkerPool:
    """The pool of :func:`worker_pool`: runs functions in its workers, and raises a stop signal
    received meanwhile at a point where it is safe to (:meth:`imap_unordered`)."""

    def __init__(self, executor: concurrent.futures.ProcessPoolExecutor, stop: StopRequest):
        self.executor = executor
        self.stop = stop  # the first stop signal received, recorded by the handler

    @property
    def signum(self) -> int | None:
        return self.stop.signum

    def check_stop(self) -> None:
        """Raise the stop signal received, if any (``KeyboardInterrupt`` for SIGINT, else
        ``SystemExit(128 + signal)``)."""
        if self.signum is not None:
            raise _stop_error(self.signum)

    def imap_unordered(self, fn: Callable[[Any], Any], jobs: Iterable[Any]) -> Iterator[Any]:
        """``fn(job)`` for every job in the workers, each result as soon as it is ready (a failed
        job's exception is raised when its turn comes). Between results it waits at most
        :data:`POLL_SECONDS` at a time, and raises a stop signal as soon as one has arrived."""
        pending = {self.executor.submit(fn, job) for job in jobs}
        while pending:
            self.check_stop()
            done, pending = concurrent.futures.wait(
                pending, timeout=POLL_SECONDS, return_when=concurrent.futures.FIRST_COMPLETED
            )
            for future in done:
                yield future.result()
        self.check_stop()


def _exit_if_stuck(manager: threading.Thread, error: BaseException) -> None:
    """Python's exit waits for the pool's manager thread without a limit. If it has not ended
    :data:`MANAGER_SECONDS` after the workers were killed (a lock left taken: a signal handler of
    the caller's that raised in the main thread), exit now with the status ``error`` would give,
    rather than hang."""
    manager.join(timeout=MANAGER_SECONDS)
    if not manager.is_alive():
        return
    if not isinstance(error, (KeyboardInterrupt, SystemExit)):
        traceback.print_exception(error)
    if isinstance(error, SystemExit) and isinstance(error.code, int):
        status = error.code
    else:
        status = 128 + signal.SIGINT if isinstance(error, KeyboardInterrupt) else 1
    say(f"the worker pool's manager thread did not end within {MANAGER_SECONDS:g} s; exiting without it",
        sys.stderr)  # fmt: skip
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


@contextmanager
def worker_pool(n_workers: int, stopped_note: str = "") -> Iterator[WorkerPool]:
    """A pool of ``n_workers`` processes that never outlives its main process.

    Args:
        n_workers: worker processes.
        stopped_note: printed to stderr after a Ctrl-C or SIGTERM stopped the pool (what was kept,
            how to go on).

    Raises:
        SystemExit: with status 128 + the signal when SIGTERM or SIGHUP arrived while the pool ran;
            KeyboardInterrupt for Ctrl-C; other exceptions of the block pass through, after the
            workers are stopped.
    """
    context = multiprocessing.get_context()
    executor = concurrent.futures.ProcessPoolExecutor(
        n_workers,
        mp_context=context,
        initializer=_watch_parent,
        initargs=(os.getpid(), context.get_start_method()),
    )
    with stop_signals_recorded(only_defaults=True) as stop:
        pool = WorkerPool(executor, stop)
        try:
            yield pool
            pool.check_stop()  # a signal after the last result still stops the job
        except BaseException as e:
            workers = list((getattr(executor, "_processes", None) or {}).values())
            manager = getattr(executor, "_executor_manager_thread", None)
            executor.shutdown(wait=False, cancel_futures=True)
            for w in workers:  # their running tasks would otherwise be waited for at exit
                w.kill()
            for w in workers:
                w.join(timeout=10)
            if isinstance(e, (KeyboardInterrupt, _Stop)):
                name = signal.Signals(e.signum).name if isinstance(e, _Stop) else "Ctrl-C"
                say(f"\n{name}: stopped the workers. {stopped_note}".rstrip(), sys.stderr)
            if manager is not None:
                _exit_if_stuck(manager, e)
            raise
        executor.shutdown(wait=True)
