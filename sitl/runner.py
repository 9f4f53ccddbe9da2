"""One runner for every batch job: blocks of references, split into chunks, flown serially or on Dask.

A job is a list of :class:`Block`\\ s. A block is the runs of one batch — one setting of a sweep, one
case of a study — over ``references`` references; ``fly(payload, lo, hi, progress)`` flies its
references ``lo..hi-1`` as *one* vectorised batch and returns a picklable piece. The runner splits
every block into chunks of references and

- with one worker, flies them in this process, one after the other (no Dask);
- otherwise sends them to Dask (``dask.distributed``): an embedded ``LocalCluster`` with one
  single-threaded worker process per worker, or an existing cluster at ``scheduler``
  (``tcp://HOST:8786``). The payload travels with the tasks (once per block, as a task of its own
  that Dask can recompute), so a worker needs the package installed but no shared disk: whatever
  the payload needs from files it carries (``sitl.sweep.portable`` ships the wind grid and polar
  files' contents).

Pieces stream back in order of completion: ``on_piece(block, lo, hi, piece)`` runs in this
process as each arrives (write it out then: a run that is interrupted keeps what it has), and
:class:`Outcome` holds them per block in reference order. A ``fly`` must key everything random
on the *global* reference index (``lo`` + the place in the chunk), never on the chunk, so that
the answer does not depend on how a block was split (``sitl.noise``); the tests hold every study
to that bit for bit.

Faults: a worker that dies has its chunks re-run elsewhere by Dask (same answer). A chunk that
raises is flown again reference by reference, to name the reference that fails; each failing
reference becomes one :class:`Failure` line, and :attr:`Outcome.missing_runs` counts the runs
lost. Ctrl-C cancels every future and raises :class:`Interrupted` with what had arrived.

``progress(chunks done, chunks in all, the running chunks' share)`` follows the job: a chunk reports
the fraction it has flown, in this process directly, on Dask as events on the job's topic.

A study calls it in a few lines::

    blocks = [Block(fly_setting, portable(job), job.references, label, runs_per_reference=len(groups))]
    outcome = run(blocks, RunOptions(workers=2), on_piece=write_rows, progress=bar)
    result = join_setting(job, outcome.pieces[0])
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import os
import signal
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from saos_companion.params import ConfigError

Fly = Callable[..., Any]                       # fly(payload, lo, hi, progress=None) -> piece
OnPiece = Callable[[int, int, int, Any], None]  # on_piece(block, lo, hi, piece)
OnBlock = Callable[[int, list], None]           # on_block(block, [(lo, hi, piece), ...] in reference order)
Progress = Callable[[int, int, float], None]    # progress(chunks done, chunks in all, the running chunks' share)
# Default split: this many chunks per worker over the whole job. One: a batch step's cost is mostly a
# fixed cost per tick (at 450 rows a tick costs ~60 % of one at 1800), so every further split of a
# block costs CPU that more chunks per worker (better balance, a finer progress bar) do not win back.
CHUNKS_PER_WORKER = 1


@dataclass
class Block:
    """The runs of one batch: ``fly`` (a module-level function, so a worker can import it) flies
    references lo..hi-1 of ``payload``."""

    fly: Fly
    payload: Any
    references: int
    label: str = ""
    runs_per_reference: int = 1


@dataclass(frozen=True)
class RunOptions:
    workers: int | None = None        # None: one per core (os.cpu_count()); 1: in this process
    scheduler: str | None = None      # an existing Dask scheduler's address; then workers is ignored
    chunk: int | None = None          # references per chunk; None: CHUNKS_PER_WORKER chunks per worker
    connect_timeout_s: float = 10.0   # how long to try to reach ``scheduler``

    def check(self) -> None:
        if self.workers is not None and self.workers < 1:
            raise ConfigError([f"--workers: expected 1 or more, got {self.workers}"])
        if self.chunk is not None and self.chunk < 1:
            raise ConfigError([f"--chunk: expected 1 or more references per chunk, got {self.chunk}"])
        if self.scheduler is not None and not self.scheduler.strip():
            raise ConfigError(["--scheduler: expected an address such as tcp://HOST:8786"])

    @property
    def local_workers(self) -> int:
        return self.workers if self.workers is not None else max(os.cpu_count() or 1, 1)

    @property
    def serial(self) -> bool:
        return self.scheduler is None and self.local_workers == 1


@dataclass
class Failure:
    block: int
    label: str
    reference: int            # the reference that raised (or the chunk's first, if it could not be told)
    references: int           # how many references this failure covers (1 once localised)
    error: str                # one line: "ValueError: ..."

    def line(self) -> str:
        where = f"{self.label}: " if self.label else ""
        what = (f"reference {self.reference}" if self.references == 1
                else f"references {self.reference}..{self.reference + self.references - 1}")
        return f"{where}{what} failed: {self.error}"


@dataclass
class Outcome:
    pieces: list[list[tuple[int, int, Any]]]          # per block: (lo, hi, piece) in reference order
    failures: list[Failure] = field(default_factory=list)
    missing_runs: int = 0
    chunks: int = 0
    workers: int = 1
    where: str = "in this process"
    wall_s: float = 0.0
    startup_s: float = 0.0         # of wall_s: starting or reaching the cluster, until its workers answered

    def complete(self, block: int) -> bool:
        return not any(f.block == block for f in self.failures)


class Interrupted(Exception):
    """Ctrl-C: the futures are cancelled; ``outcome`` holds the pieces that had arrived."""

    def __init__(self, outcome: Outcome):
        super().__init__("interrupted")
        self.outcome = outcome


def _error_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or "(no message)"
    return f"{type(exc).__name__}: {text}"


def plan_chunks(blocks: Sequence[Block], options: RunOptions, workers: int) -> list[tuple[int, int, int]]:
    """(block, lo, hi) for every chunk: ``options.chunk`` references each, or by default about
    CHUNKS_PER_WORKER chunks per worker over the job (a job of many blocks keeps its blocks whole:
    a smaller batch costs more per run, since a batch step has a fixed cost per tick)."""
    out = []
    for b, block in enumerate(blocks):
        m = block.references
        if m <= 0:
            continue
        if options.chunk is not None:
            size = options.chunk
        elif workers <= 1:
            size = m
        else:
            per_block = max(math.ceil(CHUNKS_PER_WORKER * workers / len(blocks)), 1)
            size = math.ceil(m / per_block)
        out += [(b, lo, min(lo + size, m)) for lo in range(0, m, size)]
    return out


def run(blocks: Sequence[Block], options: RunOptions = RunOptions(), on_piece: OnPiece | None = None,
        progress: Progress | None = None, on_block: OnBlock | None = None, keep: bool = True) -> Outcome:
    """Fly every block (see the module docstring); ``on_block`` runs once a block's last chunk is in
    (or failed). ``keep=False``: a block's pieces are let go once ``on_block`` has had them (a study of
    many blocks that keeps only its rows). Raises :class:`Interrupted` on Ctrl-C."""
    options.check()
    t0 = time.perf_counter()
    if options.serial:
        outcome = _Serial(blocks, on_piece, progress, on_block, keep).run(plan_chunks(blocks, options, 1))
    else:
        outcome = _Dask(blocks, options, on_piece, progress, on_block, keep).run()
    outcome.wall_s = time.perf_counter() - t0
    return outcome


class _Collector:
    """What both back ends share: the pieces, the failures, the count."""

    def __init__(self, blocks: Sequence[Block], on_piece: OnPiece | None, progress: Progress | None,
                 on_block: OnBlock | None = None, keep: bool = True):
        self.blocks = blocks
        self.on_piece = on_piece
        self.on_block = on_block
        self.keep = keep
        self.progress = progress
        self.outcome = Outcome([[] for _ in blocks])
        self.left = [block.references for block in blocks]    # references not yet in (nor failed)
        self.done = 0
        self.total = 0

    def _settled(self, b: int, count: int) -> None:
        self.left[b] -= count
        if self.left[b] == 0 and self.on_block is not None:
            self.on_block(b, sorted(self.outcome.pieces[b], key=lambda p: p[0]))
            if not self.keep:
                self.outcome.pieces[b] = []

    def piece(self, b: int, lo: int, hi: int, piece: Any) -> None:
        self.outcome.pieces[b].append((lo, hi, piece))
        if self.on_piece is not None:
            self.on_piece(b, lo, hi, piece)
        self._settled(b, hi - lo)

    def fail(self, b: int, lo: int, hi: int, error: str) -> None:
        block = self.blocks[b]
        self.outcome.failures.append(Failure(b, block.label, lo, hi - lo, error))
        self.outcome.missing_runs += (hi - lo) * block.runs_per_reference
        self._settled(b, hi - lo)

    def tick(self, partial: float = 0.0) -> None:
        if self.progress is not None:
            self.progress(self.done, self.total, partial)

    def finish(self) -> Outcome:
        for pieces in self.outcome.pieces:
            pieces.sort(key=lambda p: p[0])
        self.outcome.failures.sort(key=lambda f: (f.block, f.reference))
        self.outcome.chunks = self.total
        return self.outcome


class _Serial(_Collector):
    def run(self, chunks: list[tuple[int, int, int]]) -> Outcome:
        self.total = len(chunks)
        self.tick()
        try:
            for b, lo, hi in chunks:
                self._fly(b, lo, hi)
                self.done += 1
                self.tick()
        except KeyboardInterrupt:
            raise Interrupted(self.finish()) from None
        return self.finish()

    def _fly(self, b: int, lo: int, hi: int) -> None:
        block = self.blocks[b]
        try:
            piece = block.fly(block.payload, lo, hi, lambda f: self.tick(min(max(f, 0.0), 1.0)))
        except Exception as exc:                      # noqa: BLE001 - reported per reference, the job goes on
            if hi - lo == 1:
                self.fail(b, lo, hi, _error_line(exc))
                return
            for j in range(lo, hi):                   # which reference is it?
                self._fly(b, j, j + 1)
            return
        self.piece(b, lo, hi, piece)


def _hold(payload: Any) -> Any:
    """A block's payload as a task of its own: shipped once per worker, recomputed if lost."""
    return payload


# A remote chunk reports its progress as Dask events on the job's topic, at most this often (in
# fractions of the chunk): ~50 small messages per chunk, for a live bar and ETA.
PROGRESS_STEP = 0.02


def _fly_remote(fly: Fly, payload: Any, lo: int, hi: int, topic: str | None = None, chunk: str = "") -> Any:
    report = None
    if topic is not None:
        from distributed import get_worker
        worker = get_worker()
        last = [-1.0]

        def report(fraction: float) -> None:
            if fraction - last[0] >= PROGRESS_STEP:
                last[0] = fraction
                worker.log_event(topic, [chunk, float(fraction)])
    return fly(payload, lo, hi, report)


@contextlib.contextmanager
def _sigint_ignored():
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        yield
    finally:
        if main:
            signal.signal(signal.SIGINT, old)


# How the embedded cluster's worker processes start. "fork" on Linux: a forked worker has every module
# this process imported (numpy, scipy, the package), so it is ready in well under a second, where a
# spawned one imports them again (~2 s of CPU per worker on the 2-core machine, paid before any chunk
# flies). Only the cluster's first workers are forked, while this process holds nothing half-written
# (the files the commands stream are flushed after every write); a worker the nanny restarts later is
# spawned. Elsewhere (macOS, Windows: fork is unsafe or absent) Dask's default, spawn.
START_METHOD = "fork" if sys.platform.startswith("linux") else "spawn"


# The embedded cluster runs one worker per core, so whatever Dask does beside the chunks takes CPU from
# them. Its monitoring is for a dashboard nobody opens here, and by default it is busy: each worker's
# profiler samples the running chunk's stack 100 times a second (taking the GIL from it), every server's
# event loop checks itself 50 times a second, each worker's memory is polled 10 times a second and the
# system monitor twice. On the 2-core machine (30 s flights of the default ablation, 2 workers) that
# was ~1 s of the client process's CPU per 16 s of wall; with the intervals below about half. The
# memory limit is still enforced, checked every 2 s. An existing cluster (--scheduler) keeps its own
# settings.
EMBEDDED_CLUSTER_CONFIG = {
    "distributed.worker.multiprocessing-method": START_METHOD,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "2s",
    "distributed.admin.system-monitor.interval": "5s",
}


@contextlib.contextmanager
def _embedded_config():
    import dask
    with dask.config.set(EMBEDDED_CLUSTER_CONFIG):
        yield


def worker_probe() -> dict[str, Any]:
    """Run on every worker before a job: can it fly (the package imports), and which version."""
    import saos_companion
    import sitl.sweep  # noqa: F401 - what every chunk needs
    return {"version": saos_companion.__version__, "pid": os.getpid()}


class _Dask(_Collector):
    def __init__(self, blocks, options: RunOptions, on_piece, progress, on_block, keep):
        super().__init__(blocks, on_piece, progress, on_block, keep)
        self.options = options

    def _connect(self):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ConfigError(["running on more than one worker needs Dask: pip install 'dask[distributed]' "
                               "(or give --workers 1)"]) from None
        import saos_companion
        cluster = None
        if self.options.scheduler:
            try:
                client = Client(self.options.scheduler, timeout=f"{self.options.connect_timeout_s}s",
                                set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ConfigError([f"--scheduler {self.options.scheduler}: cannot connect: "
                                   f"{_error_line(exc)}"]) from None
        else:
            # Ctrl-C in a terminal reaches every process of the group: the embedded workers ignore it
            # (this process cancels their tasks and stops them), started so and, if restarted, told so.
            # The scheduler's HTTP endpoint on any free port (":0"), not 8787, which may be taken. Its
            # processes log nothing: the runner reports every failure itself, and what they would say
            # (heartbeats failing while the cluster stops under a running chunk) is noise to the user.
            with _sigint_ignored(), _embedded_config():
                cluster = LocalCluster(n_workers=self.options.local_workers, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=logging.CRITICAL)
            client = Client(cluster, set_as_default=False)
            from .dask_worker import IgnoreInterrupts
            client.register_plugin(IgnoreInterrupts(), name="saos-ignore-sigint")
        try:
            if self.options.scheduler:
                client.wait_for_workers(1, timeout=30)
            probes = client.run(worker_probe)
        except Exception as exc:                      # noqa: BLE001 - one line, whatever the cluster said
            client.close()
            if cluster is not None:
                cluster.close()
            raise ConfigError([f"the Dask workers cannot fly: {_error_line(exc)} (every worker needs "
                               f"saos-companion {saos_companion.__version__} installed)"]) from None
        other = {p["version"] for p in probes.values()} - {saos_companion.__version__}
        if other:
            client.close()
            if cluster is not None:
                cluster.close()
            raise ConfigError([f"the Dask workers run saos-companion {', '.join(sorted(other))}, this is "
                               f"{saos_companion.__version__}: install the same version everywhere"])
        return client, cluster

    def run(self) -> Outcome:
        from distributed import as_completed
        t0 = time.perf_counter()
        client, cluster = self._connect()
        self.outcome.startup_s = time.perf_counter() - t0
        try:
            threads = client.nthreads()
            workers = sum(threads.values())
            self.outcome.workers = workers
            self.outcome.where = (f"on {workers} worker(s) of the Dask cluster at {self.options.scheduler}"
                                  if self.options.scheduler else f"on an embedded Dask cluster of {workers} worker(s)")
            chunks = plan_chunks(self.blocks, self.options, workers)
            self.total = len(chunks)
            self.tick()
            tag = uuid.uuid4().hex[:8]
            kits = {b: client.submit(_hold, self.blocks[b].payload, key=f"payload-{b}-{tag}", pure=False)
                    for b in sorted({c[0] for c in chunks})}
            where: dict[Any, tuple[int, int, int]] = {}
            topic = self._follow(client, tag) if self.progress is not None else None

            # Every chunk depends on its block's payload, and Dask sends a task to a worker that holds its
            # dependencies: left alone, every chunk would queue on the one worker that holds the payload
            # and the others would get theirs only by work stealing, a second or two later (measured on
            # the embedded 2-worker cluster). So the chunks are dealt out over the workers as a preference
            # (a worker that dies, or is busy while another idles, gives its chunks up as usual).
            spread = itertools.cycle([a for a in sorted(threads) for _ in range(threads[a])] or [None])

            def submit(b: int, lo: int, hi: int):
                key = f"chunk-{b}-{lo}-{hi}-{tag}"
                home = next(spread)
                fut = client.submit(_fly_remote, self.blocks[b].fly, kits[b], lo, hi, topic, key, pure=False, key=key,
                                    workers=None if home is None else [home], allow_other_workers=True)
                where[fut] = (b, lo, hi)
                return fut

            pending = as_completed([submit(*c) for c in chunks], loop=client.loop)
            try:
                for fut in pending:
                    b, lo, hi = where.pop(fut)
                    self._settle_partial(fut.key)
                    if fut.status == "finished":
                        self.piece(b, lo, hi, fut.result())
                        self.done += 1
                    elif hi - lo > 1:                 # which reference raised? fly them one by one
                        for j in range(lo, hi):
                            pending.add(submit(b, j, j + 1))
                        self.total += hi - lo - 1
                    else:
                        self.fail(b, lo, hi, self._why(fut))
                        self.done += 1
                    fut.release()
                    self.tick()
            except KeyboardInterrupt:
                client.cancel(list(where) + list(kits.values()), force=True)
                raise Interrupted(self.finish()) from None
            return self.finish()
        finally:
            if self.progress is not None:
                with contextlib.suppress(Exception):
                    client.unsubscribe_topic(f"saos-progress-{tag}")
            client.close()
            if cluster is not None:
                cluster.close()

    def _follow(self, client, tag: str) -> str:
        """Subscribe to the chunks' progress events: the running chunks' fractions feed the bar
        between two chunks (the handler runs on the client's event loop thread)."""
        self._partial: dict[str, float] = {}
        self._settled_keys: set[str] = set()
        self._lock = threading.RLock()
        topic = f"saos-progress-{tag}"

        def on_event(event) -> None:
            key, fraction = event[1]
            with self._lock:
                if key in self._settled_keys:
                    return
                self._partial[key] = min(max(float(fraction), 0.0), 1.0)
                self.tick(sum(self._partial.values()))      # under the lock: never after the last chunk's

        client.subscribe_topic(topic, on_event)
        return topic

    def _settle_partial(self, key: str) -> None:
        if self.progress is None:
            return
        with self._lock:
            self._settled_keys.add(key)
            self._partial.pop(key, None)

    def tick(self, partial: float = 0.0) -> None:
        if self.progress is not None and partial == 0.0 and getattr(self, "_partial", None):
            with self._lock:
                partial = sum(self._partial.values())
        super().tick(partial)

    @staticmethod
    def _why(fut) -> str:
        try:
            exc = fut.exception()
        except Exception as other:                    # noqa: BLE001 - cancelled, or the cluster went away
            return _error_line(other)
        if exc is None:
            return f"chunk {fut.status}"
        return _error_line(exc)

