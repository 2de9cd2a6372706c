"""Run a function over work items: in this process, on a local process pool, or as Ray
tasks (``--ray auto|ADDRESS``), behind one interface.

:class:`Executor` maps a picklable function over items and yields ``(index, result)``
pairs, either in item order or as they complete. Local workers are started with the
``forkserver`` context (``spawn`` where that is missing), never ``fork``: each worker
creates its own OpenGL (OSMesa) context on first use (:mod:`render.gl_context` keeps one
per process). ``initializer(*initargs)`` runs once in every worker process before its
first item (in this process for one local worker), e.g. to pin thread counts.

Ray is imported only when asked for; a missing Ray raises :class:`grainsim.errors.InputError`
naming the extra that installs it. On a Ray cluster every node must be able to import
this package and see the paths the function writes to.

Items are handed out a few at a time (at most ``2 × workers`` in flight), in item order,
so each worker mostly sees items in increasing order and an error stops the run soon.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import pickle
from collections.abc import Callable, Iterable, Iterator, Sequence
from types import TracebackType
from typing import Any, TypeVar

from grainsim.errors import InputError

T = TypeVar("T")
R = TypeVar("R")

#: How to install the optional Ray backend.
RAY_INSTALL_HINT = "pip install 'grainsim[ray]'"

#: Per-process record of initializers already run (Ray reuses worker processes).
_INITIALIZED: set[tuple[Any, ...]] = set()


def _ensure_initialized(initializer: Callable[..., None] | None, initargs: tuple) -> None:
    if initializer is None:
        return
    key = (initializer.__module__, initializer.__qualname__, initargs)
    if key not in _INITIALIZED:
        initializer(*initargs)
        _INITIALIZED.add(key)


def _ray_call(fn: Callable[[Any], Any], item: Any, initializer: Any, initargs: tuple) -> Any:
    """The body of one Ray task."""
    _ensure_initialized(initializer, initargs)
    return fn(item)


def import_ray() -> Any:
    """The ``ray`` module, or :class:`InputError` saying how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise InputError(
            "ray", f": Ray is not installed ({exc}); install it with {RAY_INSTALL_HINT}"
        ) from exc
    return ray


def mp_context() -> multiprocessing.context.BaseContext:
    """``forkserver`` where the platform has it, else ``spawn`` (never ``fork``)."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


class Executor:
    """Maps functions over items with ``workers`` local processes or on Ray.

    Parameters
    ----------
    workers:
        Local worker processes (1: run in this process). Ignored with ``ray``.
    ray:
        None for local execution; ``"auto"`` to join the Ray cluster this machine belongs
        to (or start a local Ray when none runs); or a cluster address
        (``ray://host:10001``, ``host:6379``). An already initialised Ray is used as is.
    initializer, initargs:
        Run once per worker process before its first item (picklable).
    max_in_flight:
        Items submitted ahead of the results (default ``2 × workers``, at least 2).
    in_process:
        With one local worker, run in this process (False: in one worker process).

    Use as a context manager (or call :meth:`close`): local processes are shut down and a
    Ray this executor started is shut down.
    """

    def __init__(
        self,
        workers: int = 1,
        *,
        ray: str | None = None,
        initializer: Callable[..., None] | None = None,
        initargs: tuple = (),
        max_in_flight: int | None = None,
        in_process: bool = True,
    ) -> None:
        if not (isinstance(workers, int) and workers >= 1):
            raise InputError("workers", f" must be an integer >= 1, got {workers!r}")
        self.workers = workers
        self.ray_address = ray
        self._initializer = initializer
        self._initargs = tuple(initargs)
        self._pool: cf.ProcessPoolExecutor | None = None
        self._ray: Any = None
        self._remote: Any = None
        self._owns_ray = False
        if ray is not None:
            self._ray = import_ray()
            self._connect_ray(ray)
            cpus = int(self._ray.cluster_resources().get("CPU", 1))
            self.workers = max(1, cpus)
            self._remote = self._ray.remote(num_cpus=1)(_ray_call)
        elif workers > 1 or not in_process:
            self._pool = cf.ProcessPoolExecutor(
                max_workers=workers,
                mp_context=mp_context(),
                initializer=initializer,
                initargs=self._initargs,
            )
        self.max_in_flight = max(2, 2 * self.workers) if max_in_flight is None else max_in_flight

    @property
    def backend(self) -> str:
        """``"local"`` (this process), ``"processes"`` or ``"ray"``."""
        if self._ray is not None:
            return "ray"
        return "processes" if self._pool is not None else "local"

    def _connect_ray(self, address: str) -> None:
        ray = self._ray
        if ray.is_initialized():
            return
        self._owns_ray = True
        if address == "auto":
            try:
                ray.init(address="auto", log_to_driver=False)
            except ConnectionError:
                ray.init(include_dashboard=False, log_to_driver=False)
            return
        try:
            ray.init(address=address, log_to_driver=False)
        except (ConnectionError, ValueError) as exc:
            self._owns_ray = False
            raise InputError("ray", f" {address}: cannot connect to a Ray cluster ({exc})") from exc

    def map(
        self, fn: Callable[[T], R], items: Iterable[T], *, ordered: bool = False
    ) -> Iterator[tuple[int, R]]:
        """``(k, fn(items[k]))`` for every item: in item order when ``ordered``, else as
        they complete. A worker's exception is raised here (the remaining items are
        cancelled)."""
        work = list(items)
        if self._pool is not None:
            pickle.dumps(fn)  # fail here, not in the pool's feeder thread
        if self._ray is not None:
            results: Iterator[tuple[int, R]] = self._map_ray(fn, work)
        elif self._pool is not None:
            results = self._map_pool(fn, work)
        else:
            results = self._map_local(fn, work)
        return _in_order(results) if ordered else results

    def _map_local(self, fn: Callable[[T], R], work: Sequence[T]) -> Iterator[tuple[int, R]]:
        _ensure_initialized(self._initializer, self._initargs)
        for k, item in enumerate(work):
            yield k, fn(item)

    def _map_pool(self, fn: Callable[[T], R], work: Sequence[T]) -> Iterator[tuple[int, R]]:
        assert self._pool is not None
        pending: dict[cf.Future, int] = {}
        next_k = 0
        try:
            while next_k < len(work) or pending:
                while next_k < len(work) and len(pending) < self.max_in_flight:
                    pending[self._pool.submit(fn, work[next_k])] = next_k
                    next_k += 1
                done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                for future in sorted(done, key=pending.__getitem__):
                    k = pending.pop(future)
                    yield k, future.result()
        finally:
            for future in pending:
                future.cancel()

    def _map_ray(self, fn: Callable[[T], R], work: Sequence[T]) -> Iterator[tuple[int, R]]:
        ray = self._ray
        fn_ref = ray.put(fn)
        pending: dict[Any, int] = {}
        next_k = 0
        try:
            while next_k < len(work) or pending:
                while next_k < len(work) and len(pending) < self.max_in_flight:
                    ref = self._remote.remote(
                        fn_ref, work[next_k], self._initializer, self._initargs
                    )
                    pending[ref] = next_k
                    next_k += 1
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    k = pending.pop(ref)
                    yield k, ray.get(ref)
        finally:
            for ref in pending:
                ray.cancel(ref)

    def close(self) -> None:
        """Stop the local workers; shut down a Ray this executor started."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._ray is not None and self._owns_ray:
            self._ray.shutdown()
            self._owns_ray = False

    def __enter__(self) -> Executor:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def _in_order(results: Iterator[tuple[int, R]]) -> Iterator[tuple[int, R]]:
    buffer: dict[int, R] = {}
    want = 0
    for k, value in results:
        buffer[k] = value
        while want in buffer:
            yield want, buffer.pop(want)
            want += 1


def parallel_map(
    fn: Callable[[T], R],
    items: Iterable[T],
    *,
    workers: int = 1,
    ray: str | None = None,
    ordered: bool = False,
    initializer: Callable[..., None] | None = None,
    initargs: tuple = (),
) -> Iterator[tuple[int, R]]:
    """One-shot :meth:`Executor.map` (the executor closes when the iterator is done)."""
    with Executor(workers, ray=ray, initializer=initializer, initargs=initargs) as executor:
        yield from executor.map(fn, items, ordered=ordered)
