"""dask clusters for the executors and the robustness studies: a local one on loopback, or a
connection to a scheduler (``--scheduler``, compose.yaml)."""
from __future__ import annotations

from typing import Any


def local_client(workers: int = 2, local_directory: str | None = None) -> Any:
    """A dask client on a LocalCluster of ``workers`` single-threaded processes, on loopback
    only, with no dashboard; its workers keep their scratch files under ``local_directory``
    (default: dask's ``/tmp/dask-scratch-space``).

    ``dashboard_address=None`` alone does not do it (distributed 2026.11): the scheduler still
    starts its HTTP server on 8787 (info pages, JSON state, /health). So that server gets an
    ephemeral loopback port, and scheduler and workers serve no HTTP routes.
    """
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, local_directory=local_directory,
                               scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"})
    return Client(cluster)


def connect(address: str) -> Any:
    """A dask client for the scheduler at ``address`` (e.g. ``tcp://10.0.0.5:8786``)."""
    from distributed import Client

    if not address.startswith(("tcp://", "tls://", "inproc://")):
        raise ValueError(f"scheduler: expected an address like tcp://host:8786, got {address!r}")
    return Client(address, timeout=10)
