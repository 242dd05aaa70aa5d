"""Throughput of a 1,000-point sweep on a 2-worker Dask LocalCluster against the same
sweep on 2 local threads (docs/python.md, "Throughput on a cluster").

    python python/benches/dask_throughput.py [--points 1000] [--file F] [--t-end T]

Run from the repository's root with the package installed (a release build: `pip
install ./python`). The cluster is started and warmed by one small sweep first; each
time runs from the `sweep` call (the first task submitted) to its table (the last
result gathered). A benchmark, not a test: it prints the numbers.
"""

import argparse
import math
import statistics
import time

import pandas as pd
from dask.distributed import Client, LocalCluster, get_task_stream

import formation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--file", default="examples/fig4.formation")
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5, help="runs of each, alternating")
    ap.add_argument("--min-task-seconds", type=float, default=0.2)
    ap.add_argument("--chunk-size", type=int, default=None, help="points per task (default: by --min-task-seconds)")
    args = ap.parse_args()

    f = formation.load(args.file).with_settings(t_end=args.t_end)
    # 20 values of k1 × points/20 of gamma: 1,000 points by default.
    k1 = [0.5 + 0.1 * i for i in range(20)]
    n_gamma = math.ceil(args.points / 20)
    gamma = [0.5 + 4.0 * j / n_gamma for j in range(n_gamma)]
    grid = {"k1": k1, "gamma": gamma}
    n = len(k1) * len(gamma)

    # The package's own rule sets the chunk: at least min_task_seconds a task.
    from formation._campaign import _chunk_size

    plan = formation._formation.sweep_plan(f._core, list(grid.items()))
    chunk = args.chunk_size or _chunk_size(f, list(grid), plan, 0.05, args.min_task_seconds)

    with LocalCluster(
        n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, Client(cluster) as client:
        formation.sweep(f, {"k1": k1[:4], "gamma": gamma[:4]}, client=client, chunk_size=2)  # warm-up
        # Alternating, so that both see the same machine (a shared VM's speed drifts).
        t_local, t_dask, tasks = [], [], []
        for _ in range(args.repeat):
            start = time.perf_counter()
            local = formation.sweep(f, grid, threads=args.workers)
            t_local.append(time.perf_counter() - start)
            with get_task_stream(client=client) as stream:
                start = time.perf_counter()
                remote = formation.sweep(f, grid, client=client, chunk_size=chunk)
                t_dask.append(time.perf_counter() - start)
            tasks.extend(s["stop"] - s["start"] for d in stream.data for s in d["startstops"] if s["action"] == "compute")
            pd.testing.assert_frame_equal(local, remote)

    print(
        f"file {args.file}, t_end {args.t_end}, {n} points, chunks of {chunk} points: "
        f"tasks of {min(tasks):.3f}–{max(tasks):.3f} s (median {statistics.median(tasks):.3f} s)"
    )
    for name, times in (("local threads", t_local), ("LocalCluster procs", t_dask)):
        shown = ", ".join(f"{t:.3f}" for t in times)
        best, median = min(times), statistics.median(times)
        print(f"{name} ({args.workers}): median {median:.3f} s ({n / median:.0f} points/s), best {best:.3f} s; runs {shown}")
    ratio = statistics.median(t_local) / statistics.median(t_dask)
    print(f"ratio of throughputs cluster/local (medians): {ratio:.3f}; best/best {min(t_local) / min(t_dask):.3f}; tables equal")

if __name__ == "__main__":
    main()
