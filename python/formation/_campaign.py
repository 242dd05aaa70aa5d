"""Sweeps and verify campaigns: on local threads through the Rust engine, or as Dask
tasks on a ``dask.distributed.Client``'s workers. Both give the same table, row for
row: every point and every file runs the same deterministic computation (its seeds
come from the file and the point, not from where it runs), and the results are put
back in the grid's order."""

from __future__ import annotations

import json
import math
import os
import time
from typing import TYPE_CHECKING, Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

from . import _formation
from ._api import Formation, _is_int, _pandas, _verify_arguments, load

if TYPE_CHECKING:  # pragma: no cover
    import pandas

#: The default error bound of "converged" (``--converged-below``).
CONVERGED = 0.05

#: The least time a Dask task should take (seconds): below it the scheduler's
#: overhead per task (a few ms) and the unpickling of the formation show.
MIN_TASK_SECONDS = 0.2

GridValues = Union[str, Iterable[float]]


def _grid(grid: Union[Mapping[str, GridValues], Sequence[Tuple[str, GridValues]]]) -> List[Tuple[str, List[float]]]:
    """``{"k1": [1, 2], "delay": "0:0.01:0.002"}`` → ``[(name, values), ...]``; a string
    is ``start:stop:step`` or ``a,b,c`` as in ``--sweep NAME=...``."""
    items = grid.items() if isinstance(grid, Mapping) else grid
    out = []
    for name, values in items:
        if isinstance(values, str):
            parsed_name, parsed = _formation.parse_sweep(f"{name}={values}")
            out.append((parsed_name, parsed))
        else:
            out.append((str(name), [float(v) for v in values]))
        if not out[-1][1]:
            raise ValueError(f"`{name}` has no values: give at least one")
    if not out:
        raise ValueError("the grid is empty: give at least one setting and its values")
    return out


def _check_threads(threads: Optional[int]) -> None:
    if threads is not None and (not _is_int(threads) or threads < 1):
        raise ValueError(f"threads must be a positive integer, got {threads!r}")


def _run_chunk(formation: Formation, names: List[str], points: List[List[float]], converged_below: float) -> str:
    """One Dask task: a chunk of sweep points, one after another on the worker."""
    return _formation.run_points(formation._core, names, points, converged_below, 1)


def _gather(client: Any, futures: List[Any]) -> List[Any]:
    """The futures' results in order; a Ctrl-C (or any error) while waiting cancels
    the tasks not yet done, so that the workers do not go on with an abandoned sweep."""
    try:
        return list(client.gather(futures))
    except BaseException:
        client.cancel(futures)
        raise


def _chunks(items: List[Any], size: int) -> List[List[Any]]:
    return [items[i : i + size] for i in range(0, len(items), size)]


def sweep(
    formation: Formation,
    grid: Union[Mapping[str, GridValues], Sequence[Tuple[str, GridValues]]],
    client: Any = None,
    converged_below: float = CONVERGED,
    chunk_size: Optional[int] = None,
    min_task_seconds: float = MIN_TASK_SECONDS,
    threads: Optional[int] = None,
) -> "pandas.DataFrame":
    """Runs ``formation`` at every point of ``grid``, as ``formation simulate --sweep``
    does, and returns one row per point in grid order (the last setting varying
    fastest): a column per setting, then ``converged, reason, eq21, tail_error``, the
    final errors ``NAME.xe, NAME.ye, NAME.thetae`` per robot, and ``failure``.

    ``grid`` maps setting names (``formation.SETTINGS``) to values: a list, or a string
    ``start:stop:step`` / ``a,b,c``. Every point is validated before any runs.

    Without ``client`` the points run on ``threads`` local threads (default: all
    cores, or ``FORMATION_THREADS``). With a ``dask.distributed.Client`` they run as
    Dask tasks of ``chunk_size`` points (default: as many as take ``min_task_seconds``
    by the time of one point measured here first). The table is the same either way.
    """
    if not (isinstance(converged_below, (int, float)) and math.isfinite(converged_below) and converged_below > 0):
        raise ValueError(f"converged_below must be positive and finite, got {converged_below!r}")
    if not (math.isfinite(min_task_seconds) and min_task_seconds > 0):
        raise ValueError(f"min_task_seconds must be positive and finite, got {min_task_seconds!r}")
    _check_threads(threads)
    grid_list = _grid(grid)
    names = [n for n, _ in grid_list]
    points = _formation.sweep_plan(formation._core, grid_list)
    if client is None:
        text = _formation.run_points(formation._core, names, points, converged_below, threads)
        results = json.loads(text)
    else:
        if chunk_size is None:
            chunk_size = _chunk_size(formation, names, points, converged_below, min_task_seconds)
        if not _is_int(chunk_size) or chunk_size < 1:
            raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
        chunks = _chunks(points, int(chunk_size))
        futures = client.map(
            _run_chunk,
            [formation] * len(chunks),
            [names] * len(chunks),
            chunks,
            [converged_below] * len(chunks),
            pure=False,
        )
        results = [p for text in _gather(client, futures) for p in json.loads(text)]
    return _sweep_table(names, formation.robots, results)


def _chunk_size(
    formation: Formation, names: List[str], points: List[List[float]], converged_below: float, seconds: float
) -> int:
    """Points per task, so that a task takes at least ``seconds``: the first points
    timed here on one thread, 1, 2, 4, ... of them until 50 ms have passed (one point
    alone would count the call's own overhead as the point's)."""
    if not points:
        return 1
    k, elapsed = 1, 0.0
    while True:
        start = time.perf_counter()
        _formation.run_points(formation._core, names, points[:k], converged_below, 1)
        elapsed = time.perf_counter() - start
        if elapsed >= 0.05 or k >= len(points):
            break
        k = min(2 * k, len(points))
    one = max(elapsed / k, 1e-6)
    return max(1, min(len(points), math.ceil(seconds / one)))


def _sweep_table(names: List[str], robots: List[str], points: List[Dict[str, Any]]) -> "pandas.DataFrame":
    pd = _pandas()
    columns: Dict[str, List[Any]] = {n: [p["values"][k] for p in points] for k, n in enumerate(names)}
    for key in ("converged", "reason", "eq21", "tail_error"):
        columns[key] = [p[key] for p in points]
    nan = float("nan")
    for k, robot in enumerate(robots):
        for e in ("xe", "ye", "thetae"):
            columns[f"{robot}.{e}"] = [p["final_errors"][k][e] if p["final_errors"] else nan for p in points]
    columns["failure"] = [p["failure"] for p in points]
    # JSON has no infinity: a failed run's tail error (inf) arrives as null.
    columns["tail_error"] = [math.inf if v is None else v for v in columns["tail_error"]]
    return pd.DataFrame(columns)


Item = Union[str, "os.PathLike[str]", Formation]


def _formations(items: Iterable[Item]) -> List[Formation]:
    return [i if isinstance(i, Formation) else load(i) for i in items]


def _verify_chunk(
    formations: List[Formation], samples: Optional[int], seed: Optional[int], only: Optional[List[str]]
) -> List[Dict[str, Any]]:
    """One Dask task: verify a few formations, one after another on the worker."""
    return list(_formation.verify_many([f._core for f in formations], samples, seed, only, 1))


def verify_many(
    items: Iterable[Item],
    client: Any = None,
    samples: Optional[int] = None,
    seed: Optional[int] = None,
    only: Union[None, str, Sequence[str]] = None,
    chunk_size: int = 1,
    threads: Optional[int] = None,
) -> "pandas.DataFrame":
    """Verifies every file (a path, or a :class:`Formation`) and returns one row per
    file and claim: ``file, formation, claim, status, origin, summary, depends_on,
    verdict``. A file verify cannot run on (e.g. a numerical failure) has one row with
    ``status`` ``error`` and the reason in ``summary``. Paths are loaded (and a file
    that does not compile raises ``FormationError``) before any work starts.

    Without ``client`` the files run on ``threads`` local threads; with a
    ``dask.distributed.Client`` as Dask tasks of ``chunk_size`` files (a verify takes
    a second or more, so one file per task by default). The table is the same either way.
    """
    samples, seed, only_list = _verify_arguments(samples, seed, only)
    _check_threads(threads)
    formations = _formations(items)
    if client is None:
        results = list(_formation.verify_many([f._core for f in formations], samples, seed, only_list, threads))
    else:
        if not _is_int(chunk_size) or chunk_size < 1:
            raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
        chunks = _chunks(formations, int(chunk_size))
        n = len(chunks)
        futures = client.map(_verify_chunk, chunks, [samples] * n, [seed] * n, [only_list] * n, pure=False)
        results = [r for chunk in _gather(client, futures) for r in chunk]
    return _campaign_table(formations, results)


def _campaign_table(formations: List[Formation], results: List[Dict[str, Any]]) -> "pandas.DataFrame":
    pd = _pandas()
    rows = []
    for f, r in zip(formations, results):
        if "error" in r:
            rows.append(
                {
                    "file": f.name,
                    "formation": f.formation_name,
                    "claim": None,
                    "status": "error",
                    "origin": None,
                    "summary": r["error"],
                    "depends_on": [],
                    "verdict": "numerical_failure" if r["kind"] == "numerical" else "error",
                }
            )
            continue
        doc = json.loads(r["json"])
        for c in doc["claims"]:
            rows.append(
                {
                    "file": f.name,
                    "formation": f.formation_name,
                    "claim": c["id"],
                    "status": c["status"],
                    "origin": c["origin"],
                    "summary": c["summary"],
                    "depends_on": list(c["depends_on"]),
                    "verdict": r["verdict"],
                }
            )
    columns = ["file", "formation", "claim", "status", "origin", "summary", "depends_on", "verdict"]
    return pd.DataFrame(rows, columns=columns)
