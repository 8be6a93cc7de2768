"""Where batched work runs: in this process, in a process pool, or on a Dask cluster.

One abstraction for every stage that splits work into independent chunks (the simulation's
vertex chunks today; linearization, cover checks and robustness sampling can use the same):

* :class:`ParallelSettings` says where (``scheduler``) and how finely (``chunk_size``);
* :func:`open_executor` turns ``scheduler`` into an executor for the duration of a ``with``
  block: ``None`` runs in this process, ``"local:N"`` starts a ``dask.distributed``
  ``LocalCluster`` of ``N`` single-threaded worker processes, any other string is the address of
  a running Dask scheduler (``"tcp://host:8786"``); a ``concurrent.futures`` executor or a Dask
  ``Client`` can also be passed directly;
* :func:`run_chunks` submits one task per chunk and returns the results in chunk order (so the
  outcome does not depend on which worker finished first), with an optional progress callback;
  Ctrl-C cancels the pending tasks;
* :func:`limit_blas_threads` keeps the BLAS libraries single-threaded inside a block
  (``threadpoolctl``): the small matrix products of the integrators gain nothing from BLAS
  threads, whose spinning takes the cores from Pinocchio.

A task function must be importable at module level and its arguments picklable; results are
bit-identical to the in-process run when the task itself does not depend on the chunking.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import pickle
import re
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

from threadpoolctl import ThreadpoolController

from .errors import ParameterError, WorkerError

__all__ = [
    "Executor",
    "ForkExecutor",
    "ForkedCall",
    "ParallelSettings",
    "chunk_slices",
    "limit_blas_threads",
    "open_executor",
    "run_chunks",
    "worker_count",
]

T = TypeVar("T")

_LOCAL = re.compile(r"^local:(\d+)$")


class Executor(Protocol):
    """Anything with ``concurrent.futures``' ``submit`` (a process pool, a Dask ``Client``)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Any: ...


@dataclass(frozen=True)
class ParallelSettings:
    """Where chunked work runs and how it is cut.

    Attributes
    ----------
    scheduler
        ``None`` (this process, default), ``"local:N"`` (a Dask ``LocalCluster`` of ``N``
        workers, started and stopped around the run), or a Dask scheduler address.
    executor
        An already running executor (``concurrent.futures`` pool or Dask ``Client``); takes
        precedence over ``scheduler``.
    chunk_size
        Items (e.g. vertices) per task; default: the items split evenly over the workers
        (in-process: one chunk).
    num_threads
        OpenMP threads of Pinocchio's batch calls inside one task. Default ``None``: in this
        process 1 or 2 (the machine's cores, at most 2), whichever the run measures faster,
        re-checked as it goes (OpenMP's barriers stall when another process holds a core:
        measured 27x slower with 2 threads on a loaded 2-core machine, 1.6x faster on an idle
        one); 1 in worker processes, which already use the cores.
    blas_threads
        BLAS threads inside a task (default 1; ``None`` leaves BLAS alone). Results do not
        depend on it.
    """

    scheduler: str | None = None
    executor: Executor | None = None
    chunk_size: int | None = None
    num_threads: int | None = None
    blas_threads: int | None = 1

    def __post_init__(self) -> None:
        if self.chunk_size is not None and not (
            isinstance(self.chunk_size, int) and self.chunk_size >= 1
        ):
            raise ParameterError(f"chunk_size must be an integer >= 1, got {self.chunk_size!r}.")
        if self.num_threads is not None and not (
            isinstance(self.num_threads, int) and self.num_threads >= 1
        ):
            raise ParameterError(f"num_threads must be an integer >= 1, got {self.num_threads!r}.")
        if self.scheduler is not None:
            _check_scheduler(self.scheduler)

    @property
    def distributed(self) -> bool:
        """Whether work leaves this process."""
        return self.executor is not None or self.scheduler is not None

    def threads_per_task(self) -> int | None:
        """OpenMP threads each task uses (``None``: chosen by measurement; see ``num_threads``)."""
        if self.num_threads is not None:
            return self.num_threads
        return 1 if self.distributed else None


def _check_scheduler(address: str) -> None:
    if not isinstance(address, str) or not address.strip():
        raise ParameterError(
            f"scheduler must be 'local:N' or a Dask scheduler address, got {address!r}."
        )
    if address.startswith("local"):
        m = _LOCAL.match(address)
        if m is None or not 1 <= int(m.group(1)) <= 256:
            raise ParameterError(
                f"scheduler '{address}': use 'local:N' with N workers, 1 <= N <= 256 "
                "(e.g. local:2)."
            )


def chunk_slices(count: int, size: int | None, workers: int = 1) -> list[slice]:
    """Cut ``range(count)`` into consecutive slices of ``size`` (default: ``workers`` even parts)."""
    if count < 0:
        raise ParameterError(f"cannot cut {count} items into chunks.")
    step = size if size is not None else max(1, math.ceil(count / max(1, workers)))
    if step < 1:
        raise ParameterError(f"chunk size must be >= 1, got {step}.")
    return [slice(i, min(count, i + step)) for i in range(0, count, step)]


def worker_count(executor: Any) -> int:
    """Number of workers of an executor (best effort; 1 if unknown)."""
    for attr in ("_max_workers",):
        if isinstance(getattr(executor, attr, None), int):
            return int(getattr(executor, attr))
    info = getattr(executor, "nthreads", None)
    if callable(info):
        try:
            return max(1, len(info()))
        except Exception:  # a scheduler that does not answer: one chunk per item is still right
            return 1
    return os.cpu_count() or 1


@contextlib.contextmanager
def open_executor(settings: ParallelSettings) -> Iterator[Executor | None]:
    """The executor of ``settings`` for the block (``None``: run in this process).

    ``"local:N"`` starts a ``LocalCluster`` with ``N`` single-threaded worker processes and
    closes it (and its workers) when the block ends, also on Ctrl-C. A scheduler address
    connects a ``Client`` and closes it afterwards.

    Raises
    ------
    ParameterError
        A scheduler given without ``dask[distributed]`` installed, or one that cannot be reached.
    """
    if settings.executor is not None or settings.scheduler is None:
        yield settings.executor
        return
    try:
        from dask import distributed
    except ImportError as exc:
        raise ParameterError(
            f"scheduler '{settings.scheduler}' needs Dask: pip install 'dask[distributed]'."
        ) from exc
    m = _LOCAL.match(settings.scheduler)
    with contextlib.ExitStack() as stack:
        try:
            if m is not None:
                cluster = stack.enter_context(
                    distributed.LocalCluster(
                        n_workers=int(m.group(1)),
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                    )
                )
                client = stack.enter_context(distributed.Client(cluster))
            else:
                client = stack.enter_context(distributed.Client(settings.scheduler, timeout=10))
        except (OSError, TimeoutError) as exc:
            raise ParameterError(
                f"cannot reach the Dask scheduler '{settings.scheduler}': {exc}. Start it "
                "(dask scheduler) or use --scheduler local:N."
            ) from exc
        yield client


def run_chunks(
    executor: Executor | None,
    fn: Callable[..., T],
    tasks: Sequence[tuple[Any, ...]],
    *,
    on_result: Callable[[int, T], None] | None = None,
    window: int | None = None,
) -> list[T]:
    """Run ``fn(*args)`` for every ``args`` of ``tasks``; results in task order.

    In-process (``executor=None``) the tasks run one after the other. With an executor at most
    ``window`` tasks are out at a time (default: all of them at once), the next submitted as
    the oldest one's result is taken: with ``on_result`` that bounds the results held in
    memory. ``on_result(index, result)`` is called in task order as results arrive (e.g. to
    stream them to disk and free them: then the returned list holds ``None``). On an exception
    or Ctrl-C the pending tasks are cancelled before it propagates.
    """
    out: list[Any] = []
    if executor is None:
        for i, args in enumerate(tasks):
            res: Any = fn(*args)
            if on_result is not None:
                on_result(i, res)
                res = None
            out.append(res)
        return out
    ahead = len(tasks) if window is None else max(1, int(window))
    futures: dict[int, Any] = {}
    try:
        for i in range(len(tasks)):
            for k in range(len(out) + len(futures), min(len(tasks), i + ahead)):
                futures[k] = executor.submit(fn, *tasks[k])
            res = futures.pop(i).result()
            if on_result is not None:
                on_result(i, res)
                res = None
            out.append(res)
    except BaseException:
        for fut in futures.values():
            fut.cancel()
        raise
    return out


#: ``(len(sys.modules), controller)`` of :func:`limit_blas_threads`' last library scan.
_BLAS_SCAN: list[tuple[int, ThreadpoolController]] = []


@contextlib.contextmanager
def limit_blas_threads(count: int | None) -> Iterator[None]:
    """Limit every loaded BLAS library to ``count`` threads inside the block (``None``: no-op).

    The loaded libraries are found once (``threadpoolctl`` reads ``/proc/self/maps``: ~20 ms
    in a process with Pinocchio loaded) and found again when ``sys.modules`` has grown or
    shrunk (a native library comes with an import; ``threadpoolctl``'s own cache does the same).
    """
    if count is None:
        yield
        return
    if not _BLAS_SCAN or _BLAS_SCAN[0][0] != len(sys.modules):
        _BLAS_SCAN[:] = [(len(sys.modules), ThreadpoolController())]
    with _BLAS_SCAN[0][1].limit(limits=int(count), user_api="blas"):
        yield


class ForkedCall:
    """``fn()`` computed in a forked child process while this one goes on; :meth:`result` joins.

    The child inherits this process's memory (nothing is pickled on the way in) and sends its
    return value, or the exception it raised, back through a pipe (pickled: this is the same
    program talking to itself, never a file). It ends with ``os._exit``, so that none of this
    process's ``atexit`` work (temporary-file cleanup) runs twice. Without ``os.fork``
    (Windows), or with ``inline=True``, ``fn()`` runs at once in this process.

    The child must not use OpenMP when this process has (GNU libgomp is not fork-safe):
    Pinocchio's ``*InParallel`` calls belong in the parent. A caller that leaves without
    :meth:`result` (an exception, Ctrl-C) kills the child in :meth:`close`.
    """

    def __init__(self, fn: Callable[[], Any], *, inline: bool = False) -> None:
        self._pid: int | None = None
        self._read: int | None = None
        self._value: tuple[bool, Any] | None = None
        if inline or not hasattr(os, "fork"):
            self._value = _outcome(fn)
            return
        read_fd, write_fd = os.pipe()
        pid = os.fork()
        if pid == 0:  # pragma: no cover  (the child; its coverage is not collected)
            os.close(read_fd)
            code = 0
            try:
                payload = _dumps(_outcome(fn))
                with os.fdopen(write_fd, "wb") as out:
                    out.write(payload)
            except BaseException:
                code = 1
            finally:
                os._exit(code)
        os.close(write_fd)
        self._pid, self._read = pid, read_fd

    def result(self) -> Any:
        """The child's return value (its exception re-raised here)."""
        if self._value is None:
            assert self._read is not None and self._pid is not None
            fd, self._read = self._read, None  # the file object owns it now (and closes it)
            with os.fdopen(fd, "rb") as src:
                data = src.read()  # a Ctrl-C here leaves the child to close()
            _, status = os.waitpid(self._pid, 0)
            self._pid = None
            if not data:
                how = (
                    f"was killed by {signal.Signals(os.WTERMSIG(status)).name}"
                    if os.WIFSIGNALED(status)
                    else f"exited with status {os.waitstatus_to_exitcode(status)}"
                )
                raise WorkerError(
                    f"the forked worker process {how} without a result (SIGKILL: often the "
                    "system's out-of-memory killer; choose a smaller problem or free memory)."
                )
            self._value = pickle.loads(data)  # our own child, through its pipe
        ok, value = self._value
        if not ok:
            raise value
        return value

    def cancel(self) -> bool:
        """As :meth:`close` (what :func:`run_chunks` calls on pending tasks); ``True``."""
        self.close()
        return True

    def close(self) -> None:
        """Kill and reap the child if :meth:`result` was never called."""
        if self._read is not None:
            os.close(self._read)
            self._read = None
        if self._pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self._pid, signal.SIGKILL)
            os.waitpid(self._pid, 0)
            self._pid = None

    def __enter__(self) -> ForkedCall:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ForkExecutor:
    """An executor whose every task runs in a forked child of its own (:class:`ForkedCall`).

    For a few large tasks, one per core: nothing is pickled on the way in, the result comes
    back through the child's pipe. ``workers`` is what :func:`worker_count` reports (the
    caller cuts its work into that many chunks, or hands more chunks that many at a time:
    :func:`run_chunks`' ``window``); every task submitted forks at once. The children must use
    one OpenMP thread (see :class:`ForkedCall`).
    """

    def __init__(self, workers: int) -> None:
        self._max_workers = int(workers)

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> ForkedCall:
        """Start ``fn(*args, **kwargs)`` in a forked child."""
        return ForkedCall(functools.partial(fn, *args, **kwargs))


def _outcome(fn: Callable[[], Any]) -> tuple[bool, Any]:
    try:
        return True, fn()
    except Exception as exc:  # handed to the caller of result()
        return False, exc


def _dumps(outcome: tuple[bool, Any]) -> bytes:
    """The pickled outcome; an exception that does not pickle becomes a RuntimeError."""
    try:
        return pickle.dumps(outcome, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as exc:
        if outcome[0]:
            raise
        msg = f"{type(outcome[1]).__name__}: {outcome[1]} (and it could not be sent: {exc})"
        return pickle.dumps((False, RuntimeError(msg)))
