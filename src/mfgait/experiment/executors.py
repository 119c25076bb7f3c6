"""Where simulated trials run: one interface, :class:`concurrent.futures.Executor`, three places.

- :class:`InlineExecutor`: in this process, at ``submit`` (``[sim] workers = 1``);
- :class:`LocalProcessPool`: a local pool of worker processes (the default, ``[sim] executor = "process"``);
- :class:`DaskExecutor`: a Dask cluster (``[sim] executor = "dask"``), an existing one
  (``scheduler = "tcp://host:8786"``; its workers must have mfgait installed) or a
  ``distributed.LocalCluster`` started here (``scheduler = "local"``, one single-threaded worker process
  per ``--workers``, bound to 127.0.0.1). Needs ``pip install 'mfgait[dask]'``.

Each executor has ``submit`` / ``shutdown`` with the standard semantics, plus ``kill()``: stop now,
without waiting for running trials (after Ctrl-C the batch is re-run on resume anyway), and
``description`` for the learn header. A trial is a plain function call ``fn(setup, gains, seed)``
(:func:`mfgait.experiment.sim_eval.run_trial`), so every executor gives the same results for the same
seeds.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing as mp
import os
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

from mfgait import interrupts
from mfgait.errors import BackendError, ConfigError

#: where simulated trials run: "process" (a local pool) or "dask" (the [dask] extra); the config's [sim] executor
EXECUTORS = ("process", "dask")

DASK_CONNECT_TIMEOUT = "20s"


def _watch_parent(parent: int) -> None:
    while True:  # a killed main process must not leave its workers running
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(0)


def _init_pool_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is handled by the main process
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()


class InlineExecutor(cf.Executor):
    """Runs each call when it is submitted, in the calling thread; returns a finished future."""

    description = "in this process"

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        fut: cf.Future = cf.Future()
        try:
            result = fn(*args, **kwargs)
        except Exception as exc:  # an interrupt is not the call's result: it propagates
            fut.set_exception(exc)
        else:
            fut.set_result(result)
        return fut

    def kill(self) -> None:
        pass


class LocalProcessPool(cf.ProcessPoolExecutor):
    """A ``spawn`` process pool whose workers ignore Ctrl-C and exit when this process dies."""

    def __init__(self, workers: int) -> None:
        ctx = mp.get_context("spawn")  # no fork of a process holding threads, SQLite or MuJoCo state
        super().__init__(max_workers=workers, mp_context=ctx, initializer=_init_pool_worker)
        self.description = f"on {workers} worker process{'es' if workers != 1 else ''}"
        self._stop_key = interrupts.register(self._kill_signals)

    def _pids(self) -> list[int]:
        return list((getattr(self, "_processes", None) or {}).keys())

    def _kill_signals(self) -> None:  # for a forced exit: signals only, no locks, no waiting
        for pid in self._pids():
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass

    def kill(self) -> None:
        """Stop at once: cancel what is queued, SIGKILL the workers, reap them (no waiting for trials)."""
        procs = list((getattr(self, "_processes", None) or {}).values())
        self.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            try:
                p.kill()
            except (OSError, ValueError):
                pass
        for p in procs:
            p.join(1.0)
        interrupts.unregister(self._stop_key)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        super().shutdown(wait=wait, cancel_futures=cancel_futures)
        interrupts.unregister(self._stop_key)


class DaskExecutor(cf.Executor):
    """Trials on a Dask cluster through ``distributed.Client.get_executor`` (concurrent.futures semantics)."""

    def __init__(self, scheduler: str, workers: int) -> None:
        try:
            import distributed
        except ImportError:
            raise ConfigError("[sim] executor = \"dask\" needs Dask: pip install 'mfgait[dask]'") from None
        self._cluster = None
        self._client = None
        self._stop_key: int | None = None
        try:
            if scheduler == "local":
                self._cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address=None, silence_logs=logging.ERROR,
                )
                self._stop_key = interrupts.register(_kill_descendants)
                self.description = f"on a Dask LocalCluster of {workers} worker process{'es' if workers != 1 else ''}"
                self._client = distributed.Client(self._cluster, timeout=DASK_CONNECT_TIMEOUT)
            else:
                self._client = distributed.Client(scheduler, timeout=DASK_CONNECT_TIMEOUT)
                self.description = f"on the Dask cluster {scheduler}"
        except (OSError, TimeoutError, RuntimeError) as exc:
            self.shutdown(wait=False)
            what = "cannot start a Dask LocalCluster" if scheduler == "local" else "cannot reach the Dask scheduler"
            raise BackendError(f"[sim] scheduler = {scheduler!r}: {what} ({exc})") from None
        self._ex = self._client.get_executor(pure=False)  # a retried trial is a new task, never a cached one

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        return self._ex.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        ex = getattr(self, "_ex", None)
        if ex is not None:
            ex.shutdown(wait=wait and not cancel_futures)
            self._ex = None
        for obj in (self._client, self._cluster):
            if obj is not None:
                try:
                    obj.close()
                except Exception:  # closing a half-dead cluster must not hide what happened before
                    pass
        self._client = self._cluster = None
        if self._stop_key is not None:
            interrupts.unregister(self._stop_key)

    def kill(self) -> None:
        self.shutdown(wait=False, cancel_futures=True)


def _kill_descendants() -> None:
    """SIGKILL every descendant process (a LocalCluster's nannies and workers) on a forced exit."""
    import psutil  # a dependency of distributed

    for child in psutil.Process().children(recursive=True):
        try:
            child.kill()
        except psutil.Error:
            pass


def check_executor(kind: str, scheduler: str | None) -> None:
    """Refuse an executor that cannot work here (before anything is created)."""
    if kind == "dask":
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise ConfigError("[sim] executor = \"dask\" needs Dask: pip install 'mfgait[dask]'") from None


def make_executor(kind: str, workers: int, scheduler: str | None = None) -> cf.Executor:
    """The executor of ``[sim] executor`` (``"process"``: inline for one worker, else a local pool)."""
    if kind == "dask":
        return DaskExecutor(scheduler or "local", workers)
    if kind != "process":
        raise ConfigError(f"[sim] executor = {kind!r}: must be one of {', '.join(EXECUTORS)}")
    return InlineExecutor() if workers == 1 else LocalProcessPool(workers)
