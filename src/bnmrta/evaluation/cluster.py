"""The Dask cluster a campaign runs on: a `LocalCluster` of worker processes on this machine, or
an existing cluster's scheduler.

A local cluster binds to 127.0.0.1 with no dashboard, one thread per worker process (a mission
is single-threaded Python: processes, not threads, give parallelism) and BLAS held to one thread
per worker, so N workers use N cores. A scheduler that cannot be reached within the timeout is
`InputError` naming its address, before anything is written.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator, Sequence
from typing import Any

import distributed as _distributed

from bnmrta.errors import InputError

#: dask.distributed, seen by the type checker as Any (its API is untyped)
dist: Any = _distributed
Client = Any

#: Seconds to wait for a scheduler to answer.
CONNECT_TIMEOUT = 10.0
_ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextlib.contextmanager
def dask_client(scheduler: str | None, workers: int | None,
                timeout: float = CONNECT_TIMEOUT) -> Iterator[Client]:
    """A client of the scheduler at `scheduler`, or of a new local cluster of `workers`
    processes (default: one per core); closed (and the local cluster shut down) on exit."""
    if workers is not None and workers < 1:
        raise InputError("--workers", None, f"must be at least 1, not {workers}")
    if scheduler is not None:
        try:
            client = dist.Client(scheduler, timeout=f"{timeout}s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as e:
            raise InputError(scheduler, None, f"cannot reach the Dask scheduler: "
                                              f"{str(e).splitlines()[0] if str(e) else e!r}"
                             ) from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    cluster = dist.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None,
                           # no dashboard; the scheduler's own HTTP endpoints (health, metrics)
                           # on a free loopback port, not 8787, which another cluster may hold
                           scheduler_kwargs={"dashboard": False,
                                             "dashboard_address": "127.0.0.1:0"},
                           silence_logs=logging.ERROR, env=dict(_ONE_THREAD))
    client = dist.Client(cluster, set_as_default=False)
    client.run(_quiet_stdout)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _quiet_stdout() -> None:
    """On a local worker: send its standard output to /dev/null (HiGHS prints debugging lines
    from C++ that would scribble over the progress bar); errors still go to stderr."""
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.close(null)


def _importable(names: Sequence[str]) -> dict[str, str]:
    """On a worker: each plug-in that does not load there, with why."""
    from bnmrta.evaluation.policies import load_plugin

    bad = {}
    for name in names:
        try:
            load_plugin(name)
        except ValueError as e:
            bad[name] = str(e)
    return bad


def check_workers(client: Client, plugins: Sequence[tuple[str, str]], source: str,
                  timeout: float = CONNECT_TIMEOUT) -> int:
    """Wait for at least one worker and make sure every worker can load the plug-ins
    (`(field, name)` pairs); returns the number of workers."""
    try:
        client.wait_for_workers(1, timeout=timeout)
    except TimeoutError:
        raise InputError(str(client.scheduler.address if client.scheduler else "scheduler"),
                         None, f"no Dask worker joined within {timeout:g} s") from None
    names = sorted({name for _, name in plugins if ":" in name})
    if names:
        answers = client.run(_importable, names)
        for _worker, bad in sorted(answers.items()):
            for field, name in plugins:
                if name in bad:
                    raise InputError(source, field, f"on worker {_worker}: {bad[name]}")
    return len(client.scheduler_info(n_workers=-1)["workers"])
