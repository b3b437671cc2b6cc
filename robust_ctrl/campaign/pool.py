"""Where a campaign's draws run: process pools that survive their workers.

:func:`run_draws` runs one task per draw on an executor, or on process
pools of its own that it replaces when a worker dies:

* the draw whose worker died (OOM killer, ``kill -9``) is blamed from the
  workers' exit codes and becomes failed rows (``worker died: signal 9``),
  after ``worker_retries`` reruns; the draws the broken pool took down
  with it are not to blame and run again on a fresh pool;
* SIGTERM and SIGINT end every worker (SIGTERM, then SIGKILL after
  :data:`TERMINATE_GRACE`) and leave with ``SystemExit(143)`` /
  ``KeyboardInterrupt``, once the caller's clean-up has run;
* a campaign process that dies by any signal (``kill -9`` included) takes
  its workers with it (:func:`~robust_ctrl.lifetime.end_with_owner`);
* on a caller's Dask executor, a scheduler that stays lost for
  ``scheduler_timeout`` leaves the draws it had as missing, rather than a
  wait on a client that reconnects forever.
"""

from __future__ import annotations

import asyncio
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import (
    FIRST_COMPLETED,
    Executor,
    Future,
    ProcessPoolExecutor,
    wait,
)
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from multiprocessing.context import BaseContext
from typing import Any, Protocol, TypeVar, cast

from robust_ctrl.campaign.table import Row
from robust_ctrl.lifetime import end_with_owner, start_time

#: How long interrupted workers get to exit before they are killed, in s.
TERMINATE_GRACE = 2.0
#: How often a caller's executor is asked which futures are done, in s.
EXECUTOR_POLL = 0.2


class Indexed(Protocol):
    """A task's input: anything with its position in the campaign."""

    @property
    def index(self) -> int:
        """Position in the campaign, from 0."""
        ...


T = TypeVar("T", bound=Indexed)


# --- signals ------------------------------------------------------------------


class _Stopped(BaseException):
    """SIGTERM or SIGINT reached the campaign (see _stop_on_signals)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _SignalGuard:
    """Raises :class:`_Stopped` on the first SIGTERM / SIGINT until held."""

    def __init__(self) -> None:
        self.held = False

    def hold(self) -> None:
        """Ignore the signals from now on (a clean-up has begun)."""
        self.held = True

    def __call__(self, signum: int, frame: object) -> None:
        if not self.held:
            self.held = True
            raise _Stopped(signum)


@contextmanager
def _stop_on_signals() -> Iterator[_SignalGuard]:
    """Turn SIGTERM / SIGINT into :class:`_Stopped`, once; restore after.

    Later signals are ignored, so that the clean-up they started (ending
    the workers, writing the rows) is not itself cut short. Off the main
    thread (where Python cannot take signals) nothing is installed.
    """
    guard = _SignalGuard()
    if threading.current_thread() is not threading.main_thread():
        yield guard
        return
    previous = {s: signal.signal(s, guard) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield guard
    finally:
        for number, old in previous.items():
            signal.signal(number, old)


# --- process pools ----------------------------------------------------------------

#: In a pool worker: where it says which draw it starts (see _start_worker).
_STARTED: Any = None
#: The signals a campaign decides on: held across a worker's fork.
_HELD = {signal.SIGINT, signal.SIGTERM}


def _start_worker(started: Any, owner: int, owner_started: str | None) -> None:
    global _STARTED
    _STARTED = started
    # a worker of a dead campaign (kill -9 included) would run on forever
    end_with_owner(owner, owner_started)
    # the campaign process decides: Ctrl-C reaches the whole process group,
    # and the handlers a forked worker inherits would raise in it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    # held since the fork (see _Pool.submit): a Ctrl-C that came meanwhile
    # is now ignored, a SIGTERM ends the worker
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _HELD)


def _run_in_worker(task: Callable[[Indexed], list[Row]], draw: Indexed) -> list[Row]:
    _STARTED.put((os.getpid(), draw.index))
    return task(draw)


def _death(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        return f"worker died: signal {-exitcode}"
    if exitcode:
        return f"worker died: exit code {exitcode}"
    return "worker died"


def _ends(process: Any, timeout: float) -> bool:
    """Whether ``process`` has ended or ends within ``timeout`` s.

    Told by its sentinel, which reaps nothing: the executor's own thread
    may be reaping a broken pool's workers meanwhile, and a second
    ``join`` racing it finds no child to wait for and calls an ended
    worker alive (and its draw's signal then reads as SIGTERM).
    """
    return bool(multiprocessing.connection.wait([process.sentinel], timeout))


class _KeepingContext:
    """A multiprocessing context that keeps every process it starts.

    An executor forgets a worker once it has died, and ``active_children``
    reaps it: a worker killed before anyone listed it would leave no exit
    code to blame a draw by. Kept from its creation, each one's is read.
    """

    def __init__(self, context: Any) -> None:
        self._context = context
        self.processes: list[Any] = []

    def Process(self, *args: Any, **kwargs: Any) -> Any:  # noqa: N802
        """A process of the wrapped context, kept once made."""
        process = self._context.Process(*args, **kwargs)
        self.processes.append(process)
        return process

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            # copy and pickle look for hooks before _context is set
            raise AttributeError(name)
        return getattr(self._context, name)


class _Pool:
    """A process pool that knows which draw each of its workers runs."""

    def __init__(self, workers: int) -> None:
        self.context = _KeepingContext(multiprocessing.get_context())
        self.started = self.context.SimpleQueue()
        self.executor = ProcessPoolExecutor(
            workers,
            mp_context=cast(BaseContext, self.context),  # duck-typed
            initializer=_start_worker,
            initargs=(self.started, os.getpid(), start_time(os.getpid())),
        )
        self.running: dict[int, int] = {}

    def submit(self, task: Callable[[Any], list[Row]], draw: Indexed) -> Future:
        # the workers are forked inside submit: until their initializer
        # replaces the campaign's handlers, a Ctrl-C would raise in them
        # (a traceback per worker), so this thread holds the signals across
        # the fork (a fork inherits its mask); they reach it once it is done
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
        try:
            return self.executor.submit(_run_in_worker, task, draw)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)

    @property
    def processes(self) -> dict[int, Any]:
        """The pool's worker processes by pid, alive or not."""
        return {p.pid: p for p in self.context.processes if p.pid is not None}

    def drain(self) -> None:
        while not self.started.empty():
            pid, index = self.started.get()
            self.running[pid] = index

    def blame(self, lost: Sequence[int]) -> dict[int, str]:
        """After a break: the lost draws that killed their worker, with why.

        A worker the pool ended after the break dies of SIGTERM; one that
        died of anything else ran the draw that broke the pool (or, if it
        died before reporting, one of the lost draws it had not reported).
        When no worker died of anything but SIGTERM (e.g. a result that
        could not be read), every lost draw is blamed.
        """
        ended_here = self.end_stuck_workers()
        self.shutdown()
        self.drain()
        codes = {pid: p.exitcode for pid, p in self.processes.items()}
        codes.update(dict.fromkeys(ended_here, -signal.SIGTERM))
        worker = {index: pid for pid, index in self.running.items()}
        ended = (-signal.SIGTERM, 0, None)  # by the pool, or not at all
        culprits = {
            index: _death(codes.get(worker[index]))
            for index in lost
            if index in worker and codes.get(worker[index]) not in ended
        }
        if culprits:
            return culprits
        others = [c for c in codes.values() if c not in ended]
        unreported = [index for index in lost if index not in worker]
        if others and unreported:
            # killed before it could say which draw it had taken
            return {index: _death(others[0]) for index in unreported}
        if others:
            # an idle worker died: no draw is to blame
            return {}
        return {index: _death(codes.get(worker.get(index, -1))) for index in lost}

    def end_stuck_workers(self) -> list[int]:
        """After a break: kill the workers SIGTERM has not ended; their pids.

        The executor ends a broken pool's workers with SIGTERM and then waits
        for them with no timeout; a worker forked with the signals held (see
        :meth:`submit`) that is stuck before its initializer cannot take that
        SIGTERM, and the wait would last forever. Killed here, it counts as
        ended by the pool (no draw is blamed on it).
        """
        stuck = []
        for pid, process in self.processes.items():
            if not _ends(process, TERMINATE_GRACE):
                process.kill()
                stuck.append(pid)
        return stuck

    def terminate(self) -> None:
        """End every worker now (SIGTERM, then SIGKILL after a grace period)."""
        processes = list(self.processes.values())
        for process in processes:
            if not _ends(process, 0.0):
                process.terminate()
        for process in processes:
            if not _ends(process, TERMINATE_GRACE):
                process.kill()
        self.shutdown()

    def shutdown(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)


def _run_on_own_pools(
    workers: int,
    worker_retries: int,
    task: Callable[[T], list[Row]],
    draws: Sequence[T],
    failed_rows: Callable[[T, str], list[Row]],
    accept: Callable[[list[Row]], None],
    pools: list[_Pool],
    stop: Callable[[], bool],
) -> None:
    """Run ``draws`` on process pools of ``workers``, a fresh one after a break.

    At most ``workers`` draws are in flight, so a break loses only those.
    A draw blamed for a worker's death is failed rows once it has been
    blamed ``worker_retries + 1`` times; the other lost draws run again.
    Once ``stop()`` is true no draw starts; those in flight finish.
    """
    pending = deque(draws)
    deaths: dict[int, int] = {}
    while pending and not stop():
        pool = _Pool(workers)
        pools.append(pool)
        in_flight: dict[Future, T] = {}
        broken = False
        while (pending or in_flight) and not broken:
            while pending and len(in_flight) < workers:
                draw = pending.popleft()
                try:
                    in_flight[pool.submit(task, draw)] = draw
                except BrokenProcessPool:
                    pending.appendleft(draw)
                    broken = True
                    break
            if broken:
                break
            done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
            pool.drain()
            for future in done:
                if isinstance(future.exception(), BrokenProcessPool):
                    broken = True
                    continue
                draw = in_flight.pop(future)
                error = future.exception()
                accept(
                    future.result()
                    if error is None
                    else failed_rows(draw, f"{type(error).__name__}: {error}")
                )
            if stop():
                pending.clear()
        if not broken:
            pool.shutdown()
            continue
        # every future of a broken pool ends at once; keep what arrived
        wait(in_flight)
        lost = []
        for future, draw in in_flight.items():
            if future.exception() is None:
                accept(future.result())
            else:
                lost.append(draw)
        blamed = pool.blame([d.index for d in lost])
        retry = []
        for draw in lost:
            if draw.index in blamed:
                deaths[draw.index] = deaths.get(draw.index, 0) + 1
                if deaths[draw.index] > worker_retries:
                    accept(failed_rows(draw, blamed[draw.index]))
                    continue
            retry.append(draw)
        pending.extendleft(reversed(sorted(retry, key=lambda d: d.index)))


def _worker_died(error: BaseException) -> bool:
    """Whether an executor's error says the task's own worker died running it.

    Dask's ``KilledWorker`` blames the task for the workers that died while
    it ran (``distributed.scheduler.allowed-failures`` times): its run ended
    it, so it is a failed result. Every other error (cancelled, lost with the
    scheduler, a broken pool that cannot say whose the death was) is the
    executor's.
    """
    distributed = sys.modules.get("distributed")
    killed = getattr(distributed, "KilledWorker", None)
    return killed is not None and isinstance(error, killed)


def _scheduler_lost(executor: Executor) -> bool:
    """Whether ``executor`` is a Dask client's whose scheduler is gone.

    A client that lost its scheduler says so by its status (``connecting``
    while it tries again, then ``closed``); other executors have none.
    """
    client = getattr(executor, "_client", None)
    status = getattr(client, "status", "running")
    return status not in ("running", "newly-created")


def _run_on_executor(
    executor: Executor,
    task: Callable[[T], list[Row]],
    draws: Sequence[T],
    failed_rows: Callable[[T, str], list[Row]],
    accept: Callable[[list[Row]], None],
    futures: list[Future],
    scheduler_timeout: float | None,
    stop: Callable[[], bool],
) -> list[T]:
    """Run ``draws`` on a caller's executor; return those that are missing.

    The task never raises, so an error here is the executor's: a draw whose
    worker died while running it (Dask's ``KilledWorker``) is failed rows;
    one that was cancelled, lost with the scheduler or never submitted (the
    executor shut down) is missing, not a result. Once a Dask scheduler has
    been lost for ``scheduler_timeout`` s (never given up on when None), the
    draws not yet back are missing too. Once ``stop()`` is true the draws
    not yet back are cancelled, and not missing: they were not wanted.
    """
    owner = {}
    missing = []
    for draw in draws:
        try:
            future = executor.submit(task, draw)
        except RuntimeError:
            # shut down or broken: nothing more can start on it
            missing.append(draw)
            continue
        futures.append(future)
        owner[future] = draw
    pending = list(futures)
    lost_since: float | None = None
    while pending:
        # a future cancelled by its executor's shutdown(cancel_futures=True)
        # is done but never reported to waiters (as_completed would hang):
        # wait with a timeout and ask each future
        wait(pending, timeout=EXECUTOR_POLL, return_when=FIRST_COMPLETED)
        done = {f for f in pending if f.done()}
        pending = [f for f in pending if f not in done]
        for future in done:
            _collect(future, owner[future], failed_rows, accept, missing)
        if stop():
            for future in pending:
                future.cancel()
            pending = []
        if scheduler_timeout is None or not _scheduler_lost(executor):
            lost_since = None
            continue
        now = time.monotonic()
        lost_since = now if lost_since is None else lost_since
        if now - lost_since >= scheduler_timeout:
            # the client may wait on its loop forever: what is not back is lost
            for future in pending:
                future.cancel()
            missing += [owner[f] for f in pending]
            pending = []
    return sorted(missing, key=lambda d: d.index)


def _collect(
    future: Future,
    draw: T,
    failed_rows: Callable[[T, str], list[Row]],
    accept: Callable[[list[Row]], None],
    missing: list[T],
) -> None:
    """Accept a done future's rows, or its draw's failed rows, or miss it."""
    try:
        rows = future.result()
    # asyncio's CancelledError (Dask's cancelled futures) is no Exception
    except (Exception, asyncio.CancelledError) as error:
        if not _worker_died(error):
            missing.append(draw)
            return
        rows = failed_rows(draw, f"worker died: {type(error).__name__}: {error}")
    accept(rows)


def run_draws(
    task: Callable[[T], list[Row]],
    draws: Sequence[T],
    failed_rows: Callable[[T, str], list[Row]],
    accept: Callable[[list[Row]], None],
    finish: Callable[[], None],
    *,
    executor: Executor | None,
    workers: int,
    worker_retries: int,
    scheduler_timeout: float | None = None,
    stop: Callable[[], bool] | None = None,
) -> list[T]:
    """Run ``task(draw)`` for every draw, each draw's rows to ``accept``.

    Args:
        task: Gives a draw's rows; never raises. Must pickle (a module-level
            function or a ``functools.partial`` of one) for process pools.
        draws: The draws to run.
        failed_rows: The rows of a draw that could not run, with why.
        accept: Called in this thread with each draw's rows, as they arrive
            (computed or failed), in the order they finish.
        finish: Called last whatever happens, with SIGTERM / SIGINT still
            held off (e.g. to save the table).
        executor: Where to run; process pools of ``workers`` when None.
            On it, a draw that was cancelled, lost with the scheduler or
            never submitted is missing: neither accepted nor failed rows.
        workers: Process-pool size when ``executor`` is None; >= 1.
        worker_retries: Reruns of a draw whose process-pool worker died
            before it is failed rows; >= 0.
        scheduler_timeout: On a Dask client's executor, how long its
            scheduler may stay lost before the draws not back are missing,
            in s; None: wait for the client to give up.
        stop: Asked after each draw's rows are accepted; once true, no
            further draw starts (those in flight finish and are accepted, or
            on an executor are cancelled) and the draws left are not missing.

    Returns:
        The missing draws, in index order (none on process pools, which
        run every draw to a result).

    Raises:
        KeyboardInterrupt: On SIGINT (or from ``accept``), after the
            workers are ended and ``finish`` has run.
        SystemExit: With code 143 on SIGTERM, after the same.
    """
    pools: list[_Pool] = []
    futures: list[Future] = []
    missing: list[T] = []
    wanted = stop if stop is not None else lambda: False
    try:
        with _stop_on_signals() as guard:
            try:
                if executor is None:
                    _run_on_own_pools(
                        workers,
                        worker_retries,
                        task,
                        draws,
                        failed_rows,
                        accept,
                        pools,
                        wanted,
                    )
                else:
                    missing = _run_on_executor(
                        executor,
                        task,
                        draws,
                        failed_rows,
                        accept,
                        futures,
                        scheduler_timeout,
                        wanted,
                    )
            except BaseException:
                guard.hold()
                for pool in pools:
                    pool.terminate()
                for future in futures:
                    future.cancel()
                raise
            finally:
                # the final table is written with SIGTERM / SIGINT held off,
                # on success too: a signal must not tear it half-written
                guard.hold()
                finish()
    except _Stopped as stopped:
        if stopped.signum == signal.SIGINT:
            raise KeyboardInterrupt from None
        # the shell's code for death by a signal, as if it had not been caught
        raise SystemExit(128 + stopped.signum) from None
    return missing
