"""Backends that run independent units of work: in this process (the default) or as Ray tasks.

There is no scheduler here: :class:`LocalBackend` runs the units one after another, and
:class:`RayBackend` submits every unit as a Ray task and lets Ray place, run and retry them.
Both give :meth:`Backend.map`, which runs ``fn(shared, item)`` for every item and returns the
results in item order.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, ClassVar

from torchrt.execution.cache import MISSING, ResultCache

__all__ = ["BACKENDS", "Backend", "LocalBackend", "RayBackend", "UnitError", "get_backend"]

#: Backend names :func:`get_backend` accepts.
BACKENDS = ("local", "ray")

#: ``done(index, result)`` and ``failed(index, reason, exception)`` callbacks of ``Backend._run``.
_Done = Callable[[int, Any], None]
_Failed = Callable[[int, str, BaseException | None], None]


class UnitError(RuntimeError):
    """Units that kept failing; the other units ran to the end and their results were kept.

    Attributes:
        failures: ``(index, item, reason)`` of every failed unit, in item order; ``reason`` is
            the original exception as ``"Type: message"``.
        completed: index -> result of the units that finished (also in the cache directory,
            where one was given).
    """

    def __init__(
        self, failures: list[tuple[int, Any, str]], completed: dict[int, Any], total: int, cache_dir: Path | None
    ) -> None:
        index, item, reason = failures[0]
        more = f" (and {len(failures) - 1} more failed units)" if len(failures) > 1 else ""
        kept = f", kept in {cache_dir}" if cache_dir is not None else ""
        super().__init__(
            f"unit {index} {item!r} failed: {reason}{more}; {len(completed)} of {total} units finished{kept}"
        )
        self.failures = failures
        self.completed = completed


class Backend(ABC):
    """Runs ``fn(shared, item)`` for a list of independent items (see :meth:`map`)."""

    #: The name :func:`get_backend` knows it by.
    name: ClassVar[str]

    def map(
        self,
        fn: Callable[[Any, Any], Any],
        items: Iterable[Any],
        *,
        shared: Any = None,
        progress: bool = True,
        desc: str = "units",
        on_result: Callable[[int, Any], None] | None = None,
        cache_dir: str | os.PathLike[str] | None = None,
    ) -> list[Any]:
        """Run ``fn(shared, item)`` for every item; return the results in item order.

        Args:
            fn: a function of ``(shared, item)``; for :class:`RayBackend` it must be picklable
                (a module-level function, or anything cloudpickle takes) and its module
                importable on the workers.
            items: the units (picklable, and with a stable ``repr`` or ``key()`` for the cache).
            shared: one object every call sees (e.g. a loaded Scene). :class:`RayBackend` puts it
                in Ray's object store once and passes the reference; each worker process
                deserializes it once and reuses it for all its units.
            progress: show a tqdm bar that advances as units complete.
            desc: the bar's label.
            on_result: called as ``on_result(index, result)`` in the driver as each unit
                completes, in completion order (not for results taken from the cache).
            cache_dir: if given, each result is written there as soon as it completes
                (:class:`~torchrt.execution.cache.ResultCache`), and units with a stored result
                are not run again.

        Returns:
            ``[fn(shared, item) for item in items]``, computed or cached.

        Raises:
            UnitError: after all units ran, naming the first unit that failed (its index and
                ``repr``) and the original exception; the finished units' results are on the
                error (``completed``) and in ``cache_dir``.
        """
        items = list(items)
        cache = ResultCache(cache_dir, fn) if cache_dir is not None else None
        results: dict[int, Any] = {}
        pending: list[tuple[int, Any]] = []
        for i, item in enumerate(items):
            hit = cache.load(item) if cache is not None else MISSING
            if hit is MISSING:
                pending.append((i, item))
            else:
                results[i] = hit
        failures: list[tuple[int, Any, str]] = []
        errors: dict[int, BaseException] = {}

        from tqdm import tqdm

        bar = tqdm(total=len(items), initial=len(results), desc=desc, unit="unit", disable=not progress, leave=False)

        def done(i: int, result: Any) -> None:
            results[i] = result
            if cache is not None:
                cache.save(items[i], result)
            if on_result is not None:
                on_result(i, result)
            bar.update(1)

        def failed(i: int, reason: str, exc: BaseException | None) -> None:
            failures.append((i, items[i], reason))
            if exc is not None:
                errors[i] = exc
            bar.update(1)

        try:
            if pending:
                self._run(fn, pending, shared, done, failed, desc)
        finally:
            bar.close()
        if failures:
            failures.sort(key=lambda f: f[0])
            err = UnitError(failures, dict(sorted(results.items())), len(items), cache.directory if cache else None)
            raise err from errors.get(failures[0][0])
        return [results[i] for i in range(len(items))]

    @abstractmethod
    def _run(
        self, fn: Callable[[Any, Any], Any], pending: list[tuple[int, Any]], shared: Any, done: _Done,
        failed: _Failed, desc: str,
    ) -> None:  # fmt: skip
        """Run every pending ``(index, item)``; report each through ``done`` or ``failed``."""

    def close(self) -> None:  # noqa: B027 - a no-op unless the backend holds something
        """Release what the backend holds (a Ray session it started)."""

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class LocalBackend(Backend):
    """Runs the units one after another in this process (the default; never imports Ray).

    Each unit uses torch's intra-op threads (``torch.get_num_threads()``), so on one machine the
    local backend already uses every core for a large enough image. An exception in a unit is
    not retried (a unit is a pure function of its inputs); the other units still run.
    """

    name = "local"

    def _run(
        self, fn: Callable[[Any, Any], Any], pending: list[tuple[int, Any]], shared: Any, done: _Done,
        failed: _Failed, desc: str,
    ) -> None:  # fmt: skip
        for i, item in pending:
            try:
                result = fn(shared, item)
            except Exception as exc:
                failed(i, f"{type(exc).__name__}: {exc}", exc)
            else:
                done(i, result)

    def __repr__(self) -> str:
        return "LocalBackend()"


_LOOPBACK_SWITCH = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise ImportError(
            "the 'ray' backend needs Ray, which is not installed: pip install ray (or pip install 'torchrt[ray]')"
        ) from exc
    return ray


#: Objects a Ray worker process has fetched from the object store, by object id (see _resolve).
_WORKER_OBJECTS: dict[str, Any] = {}


def _resolve(box: list[Any] | None) -> Any:
    """The object of a boxed ObjectRef, fetched once per worker process and then reused."""
    if box is None:
        return None
    import ray

    (ref,) = box
    key = ref.hex()
    if key not in _WORKER_OBJECTS:
        if len(_WORKER_OBJECTS) >= 4:
            _WORKER_OBJECTS.clear()
        _WORKER_OBJECTS[key] = ray.get(ref)
    return _WORKER_OBJECTS[key]


def _ray_call(fn_box: list[Any], shared_box: list[Any] | None, item: Any, threads: int | None) -> Any:
    """The Ray task of one unit: ``fn(shared, item)`` with ``threads`` torch threads."""
    if threads:
        import torch

        torch.set_num_threads(threads)
    return _resolve(fn_box)(_resolve(shared_box), item)


class RayBackend(Backend):
    """Submits every unit as a Ray task; Ray places them on its workers and retries lost ones.

    With an address (the argument, else the ``RAY_ADDRESS`` environment variable) it connects to
    that running cluster (``"auto"``: the one started on this machine by ``ray start``);
    otherwise it starts a private local one of ``num_workers`` CPUs, bound to the loopback
    interface, without the dashboard, on the first :meth:`~Backend.map`. :meth:`close` (or the
    end of a ``with`` block) shuts down the session it started or connected; a session the
    caller had already started with ``ray.init`` is used and left alone.

    Args:
        address: a Ray cluster address (``"host:6379"``, ``"ray://host:10001"`` or ``"auto"``).
        num_workers: CPUs of the local cluster it starts (default: all); with an address, the
            most units in flight at once (default: no limit, Ray queues them).
        max_retries: how many times Ray reruns a unit whose worker process or node died.
        retry_exceptions: also rerun a unit that raised a Python exception (at most
            ``max_retries`` times). Off by default: a unit is a pure function of its inputs, so
            an exception would only repeat.
        threads_per_unit: torch intra-op threads of each unit, and the CPUs Ray reserves for
            it (so ``num_workers / threads_per_unit`` units run at once on the local cluster).
        **init_kwargs: further ``ray.init`` arguments (``runtime_env``, ``namespace``, ...).
    """

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        num_workers: int | None = None,
        max_retries: int = 3,
        *,
        retry_exceptions: bool = False,
        threads_per_unit: int = 1,
        **init_kwargs: Any,
    ) -> None:
        if num_workers is not None and int(num_workers) < 1:
            raise ValueError(f"num_workers must be >= 1, got {num_workers}")
        if int(max_retries) < 0:
            raise ValueError(f"max_retries must be >= 0, got {max_retries}")
        if int(threads_per_unit) < 1:
            raise ValueError(f"threads_per_unit must be >= 1, got {threads_per_unit}")
        self.address = address or os.environ.get("RAY_ADDRESS") or None
        self.num_workers = None if num_workers is None else int(num_workers)
        self.max_retries = int(max_retries)
        self.retry_exceptions = bool(retry_exceptions)
        self.threads_per_unit = int(threads_per_unit)
        self.init_kwargs = init_kwargs
        self._ray: Any = None
        self._owned = False

    def __repr__(self) -> str:
        where = self.address or f"local, {self.num_workers or os.cpu_count()} CPUs"
        return f"RayBackend({where}, max_retries={self.max_retries})"

    def connect(self) -> Any:
        """Start or join the Ray session now (otherwise done on the first map); returns the ``ray`` module."""
        if self._ray is not None:
            return self._ray
        ray = _import_ray()
        if ray.is_initialized():
            self._ray, self._owned = ray, False
            return ray
        kwargs = {"log_to_driver": True, **self.init_kwargs}
        if self.address is not None:
            ray.init(address=self.address, **kwargs)
        else:
            self._init_local(ray, kwargs)
        self._ray, self._owned = ray, True
        return ray

    def _init_local(self, ray: Any, kwargs: dict[str, Any]) -> None:
        """Start a local cluster on 127.0.0.1 only.

        Ray advertises the machine's routable address unless its cluster mode is off (the switch
        it has for laptops); turn it off while the local cluster starts (its processes inherit
        it), then restore it so that a later session in this process can join a real cluster.
        """
        from ray._private import ray_constants

        old_env, old_flag = os.environ.get(_LOOPBACK_SWITCH), getattr(ray_constants, "ENABLE_RAY_CLUSTER", None)
        os.environ[_LOOPBACK_SWITCH] = "0"
        ray_constants.ENABLE_RAY_CLUSTER = False
        try:
            ray.init(address="local", num_cpus=self.num_workers or os.cpu_count(), include_dashboard=False, **kwargs)
        finally:
            if old_env is None:
                os.environ.pop(_LOOPBACK_SWITCH, None)
            else:
                os.environ[_LOOPBACK_SWITCH] = old_env
            if old_flag is not None:
                ray_constants.ENABLE_RAY_CLUSTER = old_flag

    def close(self) -> None:
        """Shut down the Ray session this backend started or joined (the cluster itself keeps running)."""
        if self._ray is not None and self._owned:
            self._ray.shutdown()
        self._ray, self._owned = None, False

    def _run(
        self, fn: Callable[[Any, Any], Any], pending: list[tuple[int, Any]], shared: Any, done: _Done,
        failed: _Failed, desc: str,
    ) -> None:  # fmt: skip
        ray = self.connect()
        from ray.exceptions import RayError, RayTaskError

        # Boxed (in a list) so that Ray passes the references instead of resolving them for every task.
        fn_box = [ray.put(fn)]
        shared_box = [ray.put(shared)] if shared is not None else None
        task = ray.remote(_ray_call).options(
            num_cpus=self.threads_per_unit, max_retries=self.max_retries, retry_exceptions=self.retry_exceptions,
            name=f"torchrt:{desc}",
        )  # fmt: skip
        cap = self.num_workers if self.address is not None and self.num_workers else len(pending)
        queue = list(reversed(pending))
        in_flight: dict[Any, int] = {}
        try:
            while queue or in_flight:
                while queue and len(in_flight) < cap:
                    i, item = queue.pop()
                    in_flight[task.remote(fn_box, shared_box, item, self.threads_per_unit)] = i
                ready, _ = ray.wait(list(in_flight), num_returns=1)
                for ref in ready:
                    i = in_flight.pop(ref)
                    try:
                        result = ray.get(ref)
                    except RayTaskError as exc:  # the unit raised: report the original exception
                        cause = getattr(exc, "cause", None) or exc
                        failed(i, f"{type(cause).__name__}: {cause}", cause)
                    except RayError as exc:  # its worker or node died more than max_retries times
                        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                        failed(i, f"{type(exc).__name__} (after {self.max_retries} retries): {first}", exc)
                    else:
                        done(i, result)
        finally:
            for ref in in_flight:  # interrupted (Ctrl-C, or on_result raised): stop what is still queued
                try:
                    ray.cancel(ref)
                except Exception:  # best effort while unwinding
                    pass


def get_backend(name: str | Backend = "local", address: str | None = None, **kwargs: Any) -> Backend:
    """The backend called ``name`` (``"local"`` or ``"ray"``); a Backend instance is returned as it is.

    Args:
        name: a name from :data:`BACKENDS`, or a :class:`Backend`.
        address: the Ray cluster address (``"ray"`` only; default ``RAY_ADDRESS``, else a local cluster).
        **kwargs: :class:`RayBackend` arguments (``num_workers``, ``max_retries``, ...).

    Raises:
        ValueError: an unknown name (the message lists the allowed ones), or an address or
            Ray arguments for the local backend.
    """
    if isinstance(name, Backend):
        return name
    if name == "local":
        if address is not None or kwargs:
            raise ValueError("the local backend takes no address or options; use backend='ray' for a cluster")
        return LocalBackend()
    if name == "ray":
        return RayBackend(address=address, **kwargs)
    raise ValueError(f"unknown backend {name!r}; available: {', '.join(BACKENDS)}")
