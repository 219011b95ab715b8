"""Where a batch's items run: one after another here, in N worker processes here, or on a Dask cluster.

No scheduler of our own: N processes are Prefect's ProcessPoolTaskRunner, a cluster is prefect-dask's
DaskTaskRunner (an existing `dask.distributed` scheduler at tcp://HOST:PORT, or a LocalCluster of N
worker processes started for the batch). Workers share the artifact store through the filesystem;
its per-key locks and temp-file-then-rename writes keep two workers from computing one key twice.
Import Prefect-dependent parts only after `twinframe.flows.engine.prefect_env.configure`.
"""
from __future__ import annotations

import multiprocessing
import os
import re
import threading
import time
from dataclasses import dataclass
from typing import Optional

from twinframe.core.errors import ConfigError

_ADDRESS = re.compile(r"^(tcp|tls|ws|wss)://[^\s:/]+:\d{1,5}/?$")
_LOCAL = re.compile(r"^local:(\d+)$")


@dataclass(frozen=True)
class Plan:
    """How a batch runs: `serial`, `processes` (N here) or `dask` (a cluster, or a LocalCluster of N)."""

    kind: str
    workers: int = 1
    address: Optional[str] = None       # tcp://HOST:PORT of a running scheduler; None with local:N
    retries: int = 1                    # re-runs of an item whose worker process died

    def describe(self) -> str:
        if self.kind == "serial":
            return "one at a time in this process"
        if self.kind == "processes":
            return f"up to {self.workers} at once in worker processes"
        if self.address:
            return f"on the Dask cluster at {self.address}"
        return f"on a local Dask cluster of {self.workers} worker processes"

    def task_runner(self):
        """A fresh Prefect task runner for this plan (use it as a context manager)."""
        if self.kind == "processes":
            return _process_pool_runner_class()(max_workers=self.workers, initializer=exit_with_parent,
                                                initargs=(os.getpid(),), mp_context=worker_context(self.workers))
        if self.kind == "dask":
            dask_task_runner = _dask_task_runner_class()
            import dask
            # A killed worker's task is re-run elsewhere at most `retries` times, then reported failed
            # (KilledWorker). This reaches the scheduler of a LocalCluster, which runs in this process; an
            # existing cluster's scheduler reads it from its own config (see the README).
            # Worker saturation 1.0 keeps queued items on the scheduler, not on a worker: a worker that dies
            # then takes only the item it was running with it, not the ones assigned to it next.
            dask.config.set({"distributed.scheduler.allowed-failures": self.retries,
                             "distributed.scheduler.worker-saturation": 1.0})
            if self.address:
                return dask_task_runner(address=self.address)
            # Dask's statistical profiler samples every thread's stack each 10 ms, for its dashboard, which a
            # LocalCluster started for one batch has not got.
            dask.config.set({"distributed.worker.profile.enabled": False})
            if worker_context(self.workers, DASK_PRELOAD).get_start_method() == "forkserver":
                # The LocalCluster's worker processes fork from the same preloaded server (Dask spawns them
                # by default; its nanny still gives each one thread per pool).
                dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"})
            return dask_task_runner(cluster_class="distributed.LocalCluster",
                                    cluster_kwargs={"n_workers": self.workers, "threads_per_worker": 1,
                                                    "processes": True, "dashboard_address": None})
        raise ValueError(f"a {self.kind} plan has no task runner")


# What a batch worker imports before its first item, about 3 s of a core. A fork server imports it once, and
# while the batch process is still starting, so each worker forks ready instead of importing it again. The
# last three are imported by an item's first run, not by the modules before them: Prefect's client encodes
# parameters with fastapi's encoder (0.2 s), the offline interpret model compares with sklearn's metrics.
WORKER_PRELOAD = ("twinframe.flows.batch", "twinframe.flows.api", "prefect.flow_engine", "prefect.task_engine",
                  "numpy", "scipy.spatial", "cv2", "open3d", "trimesh", "sklearn.feature_extraction.text",
                  "twinframe.flows.engine.prefect_flows", "fastapi.encoders", "sklearn.metrics.pairwise")
DASK_PRELOAD = ("distributed", "prefect_dask")      # what a LocalCluster's workers import besides


# Native thread pools sized for the whole machine, in every one of N workers, oversubscribe the cores (and
# OpenMP's idle threads spin): each worker gets its share, as Dask's nanny does for its workers.
_THREAD_POOLS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def worker_context(workers: int = 1, extra: tuple[str, ...] = ()):
    """The multiprocessing context of batch workers: a fork server with WORKER_PRELOAD imported, where the
    platform has one (Linux, macOS), else spawn (what Prefect's runner uses). Call it early: the server is
    started here and imports in the background; workers forked from it wait only for what is left.

    The server is forked from nothing but a fresh interpreter that imported modules (no threads, no
    computation), which keeps forking safe; the environment it and its workers see is this process's now,
    so call it after `prefect_env.configure`. Their thread pools get cores // `workers` threads each, unless
    the environment says otherwise. The server is started once per process: the first call's settings hold."""
    global _SERVER_ENVIRONMENT
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    if _SERVER_ENVIRONMENT is not None and _SERVER_ENVIRONMENT != _environment():
        # The server runs with the environment it started with (Prefect read its API there at import): a
        # later batch in this process that reports elsewhere gets fresh interpreters instead.
        return multiprocessing.get_context("spawn")
    _SERVER_ENVIRONMENT = _environment()
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(WORKER_PRELOAD + extra))     # a module not installed is skipped
    from multiprocessing import forkserver
    share = str(max(1, cores() // max(workers, 1)))
    unset = [name for name in _THREAD_POOLS if name not in os.environ]
    os.environ.update({name: share for name in unset})        # seen by the server (and its workers) only
    try:
        forkserver.ensure_running()         # returns at once; the server imports while we go on
    finally:
        for name in unset:
            os.environ.pop(name, None)
    return ctx


_SERVER_ENVIRONMENT: Optional[dict[str, str]] = None


def _environment() -> dict[str, str]:
    """What a worker's behaviour depends on in the environment: Prefect's and twinframe's settings, the paths."""
    return {k: v for k, v in os.environ.items()
            if k.startswith(("PREFECT_", "TWINFRAME_", "DASK_")) or k in ("PYTHONPATH", "PATH", "HOME")}


def start_workers_early(plan: Plan) -> None:
    """Start the fork server of a plan whose workers are processes forked here (`processes`, a LocalCluster), so
    that its imports overlap the batch's own start-up."""
    if plan.kind == "processes":
        worker_context(plan.workers)
    elif plan.kind == "dask" and not plan.address:
        worker_context(plan.workers, DASK_PRELOAD)


def exit_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """Worker-process initializer: end this worker soon after the batch process that started it is gone.

    A pool worker waits for its next item forever; when the batch is killed (SIGKILL, an OOM kill, a
    closed terminal) nobody would tell it to stop, and idle workers would pile up over the days. A worker
    forked by a fork server is that server's child, and the server exits with the batch process: either
    way the worker's parent changes when the batch is gone.
    """
    started_under = os.getppid()

    def watch() -> None:
        while os.getppid() == started_under and _alive(parent_pid):
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="twinframe-exit-with-parent", daemon=True).start()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:                     # alive, someone else's (a reused pid): the parent check decides
        return True
    return True


def cores() -> int:
    """The cores this process may use (its CPU affinity, which containers and `taskset` narrow)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                      # macOS
        return os.cpu_count() or 1


def plan(items: int, workers: Optional[int] = None, cluster: Optional[str] = None, retries: int = 1) -> Plan:
    """The plan for `items` items: a cluster when one is named, else `workers` (default: the cores here).

    One worker (or one item) runs in this process, as a plain sequence, with nothing to start.
    """
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers {workers}: must be at least 1; leave it out to use the {cores()} cores here")
    if retries < 0:
        raise ConfigError(f"batch.retries {retries}: must be 0 or more")
    if cluster:
        cluster = cluster.strip()
        local = _LOCAL.match(cluster)
        if local:
            n = int(local.group(1))
            if n < 1:
                raise ConfigError(f"--cluster {cluster}: a local cluster needs at least one worker, e.g. local:2")
            return Plan("dask", workers=n, retries=retries)
        if not _ADDRESS.match(cluster):
            raise ConfigError(f"--cluster {cluster!r}: expected the address of a running Dask scheduler, "
                              "tcp://HOST:PORT (e.g. tcp://10.0.0.5:8786, as `dask scheduler` prints it), "
                              "or local:N to start N worker processes here")
        return Plan("dask", address=cluster.rstrip("/"), retries=retries)
    n = min(workers or cores(), max(items, 1))
    return Plan("serial" if n == 1 else "processes", workers=n, retries=retries)


def _process_pool_runner_class():
    import prefect.task_runners as prefect_task_runners
    from prefect.task_runners import ProcessPoolTaskRunner

    class WorkerSafeProcessPoolTaskRunner(ProcessPoolTaskRunner):
        """Prefect's process pool, with workers from `mp_context` and safe to leave after a worker was killed.

        Prefect's runner always spawns its workers (a fresh interpreter that imports everything again) and
        takes no start method; its `__enter__` is given the context asked for instead, which it uses for
        both the pool and the message queue the workers write to.

        The workers send their logs and events through one multiprocessing queue whose write lock they
        share. A worker killed while writing keeps that lock forever: Prefect's shutdown message then
        never gets through, its forwarding thread is left running, and at interpreter exit
        multiprocessing joins the queue's feeder thread, which waits for the lock: the batch process
        never exits. Cancelling that join (the documented remedy) lets it exit.
        """

        def __init__(self, *args, mp_context=None, **kwargs):
            super().__init__(*args, **kwargs)
            self._mp_context = mp_context

        def __enter__(self):
            if self._mp_context is None:
                return super().__enter__()
            prefect_task_runners.multiprocessing = _WithContext(self._mp_context)
            try:
                return super().__enter__()
            finally:
                prefect_task_runners.multiprocessing = multiprocessing

        def duplicate(self):
            twin = super().duplicate()
            twin._mp_context = self._mp_context
            return twin

        def __exit__(self, *exc):
            try:
                super().__exit__(*exc)
            finally:
                queue = getattr(self, "_subprocess_message_queue", None)     # left set when shutdown stalled
                if queue is not None:
                    queue.cancel_join_thread()

    return WorkerSafeProcessPoolTaskRunner


class _WithContext:
    """The multiprocessing module as Prefect's runner sees it while it starts: any context asked for is ours."""

    def __init__(self, ctx):
        self._ctx = ctx

    def get_context(self, method=None):
        return self._ctx

    def __getattr__(self, name):
        return getattr(multiprocessing, name)


def _dask_task_runner_class():
    try:
        from prefect_dask import DaskTaskRunner
    except ImportError:
        raise ConfigError("running a batch on a Dask cluster needs prefect-dask and distributed, which are not "
                          "installed; install them with `pip install 'twinframe[dask]'` (on the workers too), "
                          "or run on this machine with --workers N") from None
    return DaskTaskRunner


def worker_died(exc: BaseException) -> bool:
    """True when an item failed because the process running it died, not because of the item itself."""
    from concurrent.futures.process import BrokenProcessPool
    if isinstance(exc, BrokenProcessPool):
        return True
    return type(exc).__name__ == "KilledWorker"       # distributed.scheduler.KilledWorker, without importing dask
