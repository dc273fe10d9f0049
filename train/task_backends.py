"""Where cross-validation tasks run: in this process, in worker processes on this machine, or on a Ray cluster.

Every backend takes the same tasks and yields ``(index, result)`` as each finishes, in whatever order they end.
A task's result is what ``run_task`` returned, or a failed row with its error: a task is tried at most twice
(a raised error or a dead worker process), then reported, never silently missing. Tasks share the data path
and the output folder through the filesystem (a shared filesystem on a cluster); they send back only their
small result dictionary.
"""

from __future__ import annotations

import importlib.util
import logging
import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from imuedge.core.errors import ConfigError

BACKENDS = ("local", "ray")
ATTEMPTS = 2  # the first try and one retry, in every backend (Ray: max_retries=1)

TaskResult = dict[str, Any]


def execute_tasks(tasks: Sequence[Any], run: Callable[[Any], TaskResult], failed_row: Callable[[Any, str], TaskResult],
                  backend: str = "local", workers: int = 1, address: str | None = None,
                  cpus_per_task: int = 1) -> Iterator[tuple[int, TaskResult]]:
    """``(index, result)`` per task as it finishes. ``run`` must be importable by name (worker processes and
    Ray workers import it); ``failed_row(task, error)`` is the row of a task that failed twice."""
    check_backend(backend, address)
    if backend == "ray":
        return _run_on_ray(tasks, run, failed_row, workers, address, cpus_per_task)
    if workers <= 1 or len(tasks) <= 1:
        return ((i, _try_twice(run, failed_row, task)) for i, task in enumerate(tasks))
    return _run_in_worker_processes(tasks, run, failed_row, workers)


def check_backend(backend: str, address: str | None) -> None:
    """A ConfigError for a backend that cannot run here, before any work."""
    if backend not in BACKENDS:
        raise ConfigError(f"--backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if address is not None and backend != "ray":
        raise ConfigError("--address is a Ray cluster's address: it needs --backend ray")
    if backend == "ray" and not _ray_installed():
        raise ConfigError(RAY_MISSING)


RAY_MISSING = '--backend ray needs Ray: pip install "imuedge[cluster]" (or pip install ray)'


def _ray_installed() -> bool:
    try:
        return importlib.util.find_spec("ray") is not None
    except ValueError:  # a module entry without a spec (set to None to hide it)
        return False


def _try_twice(run, failed_row, task) -> TaskResult:
    """One retry of a task that raised; the second error is the reported one."""
    try:
        return run(task)
    except Exception:  # noqa: BLE001 — retried once, as a Ray task is
        pass
    try:
        return run(task)
    except Exception as exc:  # noqa: BLE001 — reported in the table as failed, with its error
        return failed_row(task, f"{type(exc).__name__}: {exc} (failed twice)")


def _run_in_worker_processes(tasks, run, failed_row, workers: int) -> Iterator[tuple[int, TaskResult]]:
    """A pool of spawned processes (a forked child of a process that has started torch's threads can deadlock).
    A worker that dies (out of memory, a signal) breaks the pool: every task it had not finished is run again
    once in a fresh pool, then reported failed."""
    lost_count = [0] * len(tasks)
    pending = list(range(len(tasks)))
    while pending:
        lost = []
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(_try_twice, run, failed_row, tasks[i]): i for i in pending}
            for future in as_completed(futures):
                i = futures[future]
                try:
                    yield i, future.result()
                except BrokenProcessPool as exc:
                    lost_count[i] += 1
                    if lost_count[i] < ATTEMPTS:
                        lost.append(i)
                    else:
                        yield i, failed_row(tasks[i], f"worker died twice: {type(exc).__name__}: {exc}")
        pending = sorted(lost)


def _run_on_ray(tasks, run, failed_row, workers: int, address: str | None,
                cpus_per_task: int) -> Iterator[tuple[int, TaskResult]]:
    """Each task one Ray task of ``cpus_per_task`` CPUs, retried once by Ray itself (a raised error or a dead
    worker). ``address`` None starts a Ray instance of ``workers`` CPUs on this machine for this run; "auto" or
    HOST:PORT joins a running cluster (``ray start --head``)."""
    ray = _import_ray()
    if address is None:
        # "local": a new instance even where another runs on this machine (None would join that one)
        ray.init(address="local", num_cpus=workers * cpus_per_task, include_dashboard=False, logging_level=logging.WARNING)
    else:
        _send_the_local_token_to_an_explicit_address(address)
        try:
            ray.init(address=address, logging_level=logging.WARNING)
        except ConnectionError as exc:
            raise ConfigError(f"--address {address}: cannot join a Ray cluster there ({exc})") from None
    try:
        remote = ray.remote(num_cpus=cpus_per_task, max_retries=ATTEMPTS - 1, retry_exceptions=True)(run)
        refs = {remote.remote(task): i for i, task in enumerate(tasks)}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            i = refs.pop(ready[0])
            yield i, _ray_result(ray, ready[0], tasks[i], failed_row)
    finally:
        ray.shutdown()  # a job's tasks still running end with their driver


def _send_the_local_token_to_an_explicit_address(address: str) -> None:
    """Ray (2.5x–2.6x) turns token authentication on by itself where a token file exists (~/.ray/auth_token,
    written by any local ``ray.init()``): ``ray start`` then wants the token, and ``ray.init(address="auto")``
    sends it, but ``ray.init(address=HOST:PORT)`` does not, and is refused. Do as "auto" does for an explicit
    address too, with Ray's own function (a cluster without authentication ignores the token; an explicit
    RAY_AUTH_MODE is kept). A Ray without that function has no such rule: nothing to do."""
    if address == "auto":
        return
    try:
        from ray._private.authentication.authentication_token_setup import maybe_enable_token_auth_if_token_available
    except ImportError:
        return
    maybe_enable_token_auth_if_token_available(warn_if_disabled=False)


def _ray_result(ray, ref, task, failed_row) -> TaskResult:
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:  # the task raised on both tries: its own error
        cause = exc.cause if exc.cause is not None else exc
        return failed_row(task, f"{type(cause).__name__}: {cause} (failed twice)")
    except ray.exceptions.RayError as exc:  # the worker died on both tries, or the node was lost
        return failed_row(task, f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''} (failed twice)")


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ConfigError(RAY_MISSING) from None
    return ray
