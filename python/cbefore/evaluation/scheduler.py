"""Where evaluation work runs: in this process, on local worker processes, or on Dask
distributed (``local-dask`` starts a loopback-only ``LocalCluster``; ``tcp://host:port``
connects to a running one, whose workers must see the flight files at the same paths).

:func:`map_tasks` returns the results in the order of the inputs whatever the scheduler, so a
result never depends on where it was computed.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, TypeVar

from cbefore.errors import ConfigError

__all__ = ["SCHEDULERS", "map_tasks"]

#: Accepted scheduler names (besides ``tcp://`` / ``tls://`` addresses).
SCHEDULERS = ("processes", "local-dask")

T = TypeVar("T")
R = TypeVar("R")


@dataclass
class _Dask:
    client: Any
    cluster: Any = None

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _dask(scheduler: str, jobs: int) -> _Dask:
    try:
        from distributed import Client, LocalCluster
    except ImportError as e:  # pragma: no cover - dependency declared in pyproject
        raise ConfigError(
            f"--scheduler {scheduler} needs Dask distributed: pip install 'dask[distributed]'"
        ) from e
    if scheduler == "local-dask":
        cluster = LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=max(1, jobs),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
        return _Dask(client=Client(cluster), cluster=cluster)  # type: ignore[no-untyped-call]
    if scheduler.startswith(("tcp://", "tls://")):
        try:
            return _Dask(client=Client(scheduler, timeout="10s"))  # type: ignore[no-untyped-call]
        except OSError as e:
            raise ConfigError(f"cannot reach the Dask scheduler {scheduler}: {e}") from e
    raise ConfigError(f"scheduler {scheduler!r}; allowed: processes, local-dask, tcp://host:port")


def map_tasks(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    scheduler: str = "processes",
    jobs: int = 1,
    progress: Callable[[int], None] | None = None,
) -> list[R]:
    """``[fn(x) for x in items]`` on the scheduler; ``progress(1)`` after each item. ``fn`` and
    the items must pickle for anything but one local job."""
    if scheduler == "processes":
        if jobs <= 1 or len(items) <= 1:
            out = []
            for x in items:
                out.append(fn(x))
                if progress:
                    progress(1)
            return out
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
            out = []
            for r in pool.map(fn, items):
                out.append(r)
                if progress:
                    progress(1)
            return out
    from distributed import as_completed

    dk = _dask(scheduler, jobs)
    try:
        futures = dk.client.map(fn, list(items), pure=False)
        done: dict[int, R] = {}
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures):  # type: ignore[no-untyped-call]
            done[index[fut.key]] = fut.result()
            if progress:
                progress(1)
        return [done[i] for i in range(len(futures))]
    finally:
        dk.close()
