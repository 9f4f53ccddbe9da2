"""What the runner installs on the workers of its embedded Dask cluster (imported only with Dask)."""

from __future__ import annotations

import signal
import threading

from distributed import WorkerPlugin


class IgnoreInterrupts(WorkerPlugin):
    """The worker process ignores SIGINT: Ctrl-C in a terminal reaches every process of its group,
    and the client, not the worker, decides what it means (cancel the tasks, stop the cluster).
    Registered on the cluster, it also covers a worker its nanny restarts."""

    def setup(self, worker) -> None:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
