"""How the dashboard's server process yields the CPU to the experiment it shows.

A display must never slow the experiment: on a lab's robot PC (or a 2-core laptop) the dashboard's request
handling, document builds and model views run next to the learner's proposals (BLAS) and its simulation
workers. So the server process (the child of ``mfgait learn --dashboard``, and ``mfgait dashboard STUDY``,
which may serve a study that a learner in another process is writing) lowers its own CPU priority to
``niceness`` (default 19, the lowest: it then runs on time the experiment leaves idle) and its BLAS/OpenMP
thread pools to ``blas_threads`` (default 1: a model view is small linear algebra, and two BLAS threads of
the display would wake on both cores the learner uses). With no experiment running, both cost nothing but
a slower model view. ``mfgait dashboard --niceness 0`` serves at the normal priority.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass
from typing import Any

from mfgait.errors import ConfigError

#: the environment variables that BLAS and OpenMP libraries read when they load (set for the child process
#: before it starts, and for any worker it starts)
THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class ServerPriority:
    """The dashboard server's CPU priority (see the module docstring); validated when made."""

    niceness: int = 19
    blas_threads: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.niceness, bool) or not isinstance(self.niceness, int) or not 0 <= self.niceness <= 19:
            raise ConfigError(f"--niceness {self.niceness!r}: must be an integer in 0..19 (19: the lowest priority)")
        if isinstance(self.blas_threads, bool) or not isinstance(self.blas_threads, int) or self.blas_threads < 1:
            raise ConfigError(f"dashboard blas_threads {self.blas_threads!r}: must be an integer >= 1")

    def env(self) -> dict[str, str]:
        """Environment variables for a process started to serve the dashboard (read when BLAS loads)."""
        return {k: str(self.blas_threads) for k in THREAD_ENV}

    def apply(self) -> dict[str, Any]:
        """Lower this process's priority (never raise it: an already nicer process stays as it is) and limit
        the BLAS/OpenMP pools of numpy and scipy, loaded here so that the limit reaches them; the environment
        gets :meth:`env` for the libraries and workers that load later. Returns what was set (``niceness``:
        None where the OS refuses)."""
        nice: int | None = None
        with contextlib.suppress(OSError, AttributeError):  # not permitted or not POSIX: normal priority
            now = os.getpriority(os.PRIO_PROCESS, 0)
            if self.niceness > now:
                os.setpriority(os.PRIO_PROCESS, 0, self.niceness)
            nice = os.getpriority(os.PRIO_PROCESS, 0)
        os.environ.update(self.env())
        threads = None
        try:
            import numpy  # noqa: F401 - loads the BLAS that threadpoolctl then limits
            import scipy.linalg  # noqa: F401 - scipy's own OpenBLAS
            from threadpoolctl import threadpool_limits
        except ImportError:
            pass
        else:
            threadpool_limits(limits=self.blas_threads)  # process-wide, for the rest of the process
            threads = self.blas_threads
        return {"niceness": nice, "blas_threads": threads}


DEFAULT = ServerPriority()
