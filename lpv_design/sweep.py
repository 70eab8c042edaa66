"""Independent sweep tasks run serially, on local worker processes, or on a Dask cluster.

Patch designs of a bank, points of an HQ/μ grid and Monte Carlo flights are independent of
each other; :func:`run_tasks` runs ``fn(item)`` for every item and returns the results in
the order of the items, whatever the executor:

* ``workers=None`` or ``1`` and no ``scheduler``: in this process, one after the other;
* ``workers=N``: a Dask ``LocalCluster`` of ``N`` worker processes (one thread each) on this
  machine, started and stopped by the call;
* ``scheduler="tcp://host:8786"``: an existing Dask distributed cluster
  (``dask scheduler`` on one machine, ``dask worker tcp://host:8786`` on each of the others;
  every worker needs this package installed in the same version).

A task whose worker dies (killed, out of memory) is run again on another worker by the Dask
scheduler; a task that *raises* is retried ``retries`` times and then its exception is raised
here, naming the item. Progress is one bar step per finished task, on stderr
(:mod:`lpv_design.progress`). ``fn`` and the items must be picklable (module-level functions).
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

from lpv_design.errors import LPVError
from lpv_design.progress import progress_bar

__all__ = ["run_tasks"]


def run_tasks(fn: Callable[[Any], Any], items: Sequence[Any], *, workers: int | None = None,
              scheduler: str | None = None, retries: int = 1, progress: bool = False,
              label: str = "sweep") -> list:
    """``[fn(item) for item in items]`` on the chosen executor, in the order of ``items``.

    Parameters
    ----------
    fn : callable
        A picklable function of one item.
    items : sequence
        The task inputs (picklable).
    workers : int, optional
        Number of local worker processes (``>= 1``); ignored with ``scheduler``.
    scheduler : str, optional
        Address of a running Dask scheduler, e.g. ``"tcp://10.0.0.5:8786"``.
    retries : int
        How many more times a task that raised is run before the sweep fails (``>= 0``).
    progress : bool
        Draw a progress bar on stderr, one step per finished task.
    label : str
        The bar's label.

    Returns
    -------
    list
        The results, ``result[i] = fn(items[i])``.

    Raises
    ------
    LPVError
        Bad ``workers``/``retries``, or a task that still fails after its retries (the item
        and the error are named; the original exception is chained).
    """
    items = list(items)
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise LPVError(f"workers must be an integer >= 1, got workers={workers!r}")
    if not isinstance(retries, int) or retries < 0:
        raise LPVError(f"retries must be an integer >= 0, got retries={retries!r}")
    bar = progress_bar(len(items), label) if progress else None
    try:
        if scheduler is None and (workers is None or workers == 1):
            return _serial(fn, items, retries, bar)
        return _dask(fn, items, workers, scheduler, retries, bar)
    finally:
        if bar is not None:
            bar.close()


def _serial(fn, items, retries, bar):
    out = []
    for item in items:
        for attempt in range(retries + 1):
            try:
                out.append(fn(item))
                break
            except Exception as exc:      # the same contract as the cluster: retry, then name it
                if attempt == retries:
                    raise LPVError(f"sweep task {item!r} failed after {retries + 1} attempt(s): "
                                   f"{type(exc).__name__}: {exc}") from exc
        if bar is not None:
            bar.update(1)
    return out


def _dask(fn, items, workers, scheduler, retries, bar):
    # here, not at the top: distributed takes seconds to import and serial sweeps never need it
    from distributed import Client, LocalCluster, as_completed

    if scheduler is not None:
        client, cluster = Client(scheduler), None
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0")
        client = Client(cluster)
    try:
        futures = client.map(fn, items, retries=retries, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures):
            if fut.status == "error":
                exc = fut.exception()
                raise LPVError(f"sweep task {items[index[fut.key]]!r} failed after {retries + 1} "
                               f"attempt(s): {type(exc).__name__}: {exc}") from exc
            if bar is not None:
                bar.update(1)
        return client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
