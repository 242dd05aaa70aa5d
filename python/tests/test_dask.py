"""Sweeps and verify campaigns on a real Dask cluster — a scheduler and two worker
*processes* — give the same tables as on local threads."""

import pytest

pd = pytest.importorskip("pandas")  # `pip install "./python[test]"`

import formation
from conftest import EXAMPLES

distributed = pytest.importorskip("distributed")

# One cluster per test process: with pytest-xdist (`-n 2 --dist loadgroup`, as CI
# runs) these tests stay together on one worker.
pytestmark = pytest.mark.xdist_group("dask")


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
    )
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_the_workers_are_other_processes(client):
    import os

    pids = set(client.run(os.getpid).values())
    assert len(pids) == 2 and os.getpid() not in pids


def test_a_sweep_on_the_cluster_is_the_local_sweep(client):
    f = formation.load("examples/etsro-sampled.formation")
    grid = {"delay": "0:0.004:0.001", "k1": [0.8, 1.2]}
    local = formation.sweep(f, grid)
    remote = formation.sweep(f, grid, client=client, chunk_size=3)
    pd.testing.assert_frame_equal(local, remote)
    assert len(local) == 10 and list(local.columns[:2]) == ["delay", "k1"]
    # Grid order: the last setting varies fastest.
    assert local["delay"].tolist()[:2] == [0.0, 0.0] and local["k1"].tolist()[:2] == [0.8, 1.2]


def test_a_campaign_of_a_hundred_and_twenty_points(client):
    f = formation.load("examples/fig4.formation").with_settings(t_end=8.0)
    grid = {"k1": [0.5 + 0.25 * i for i in range(12)], "gamma": [0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 1.5, 3.0]}
    local = formation.sweep(f, grid, threads=2)
    remote = formation.sweep(f, grid, client=client)  # chunked by a timed first point
    one_thread = formation.sweep(f, grid, threads=1)
    assert len(local) == 120
    pd.testing.assert_frame_equal(local, remote)
    pd.testing.assert_frame_equal(local, one_thread)
    assert local["reason"].isin(["converged", "above_tolerance", "numerical_failure"]).all()


def test_verify_many_on_the_cluster_is_the_local_campaign(client):
    items = [formation.load(p) for p in EXAMPLES[:4]] + [
        formation.load("examples/fig4.formation").with_settings(k1=0.7, eps_omega=0.5)
    ]
    only = ["assumption1.regular", "eq21.gain_condition", "eq19.lyapunov", "formation.sanity"]
    local = formation.verify_many(items, only=only, samples=500)
    remote = formation.verify_many(items, client=client, only=only, samples=500)
    pd.testing.assert_frame_equal(local, remote)
    assert list(local.columns) == ["file", "formation", "claim", "status", "origin", "summary", "depends_on", "verdict"]
    assert len(local) == len(items) * len(only)
    # Each block of rows is the file's own report, in the order given.
    for k, f in enumerate(items):
        rows = local.iloc[k * len(only) : (k + 1) * len(only)]
        report = f.verify(only=only, samples=500)
        assert rows["file"].tolist() == [f.name] * len(only)
        assert rows["claim"].tolist() == report.claims["id"].tolist()
        assert rows["status"].tolist() == report.claims["status"].tolist()
        assert rows["summary"].tolist() == report.claims["summary"].tolist()


def test_verify_many_takes_paths(client):
    local = formation.verify_many(["examples/fig5.formation"], only=["assumption1.regular"])
    assert local["file"].tolist() == ["examples/fig5.formation"]
    assert local["status"].tolist() == ["proved"]
    with pytest.raises(formation.FormationError):
        formation.verify_many(["tests/inputs/errors/syntax.formation"], client=client)


def test_an_interrupted_gather_cancels_the_remaining_tasks(client, sigint_raises):
    import os
    import signal
    import threading
    import time

    f = formation.load("examples/etsro-experiment1.formation").with_settings(t_end=3000.0)
    threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
    with pytest.raises(KeyboardInterrupt):
        formation.sweep(f, {"k1": [1.0 + 0.01 * i for i in range(40)]}, client=client, chunk_size=1)
    # The cluster is free again at once: the cancelled tasks do not hold the workers.
    deadline = time.time() + 10
    while time.time() < deadline and any(client.processing().values()):
        time.sleep(0.05)
    assert not any(client.processing().values()), "the abandoned tasks were cancelled"
    small = formation.sweep(formation.load("examples/fig4.formation"), {"k1": [1.0]}, client=client)
    assert len(small) == 1
