"""``run_study(scheduler=...)``: the trial grid on a 2-worker Dask LocalCluster equals the local run."""
from __future__ import annotations

import pytest

from lane_following.evaluation.study import StudyPlan, plan_jobs, run_study

distributed = pytest.importorskip("distributed")

# Measured per-frame times differ between runs; everything else is a function of the setup (fixed latency).
MEASURED = ("frame_ms_p50", "frame_ms_p99")


def _plan() -> StudyPlan:
    return StudyPlan(algorithms=("largest_contour",), lanes=("outer",), laps=1, attempts=1, top_speeds={},
                     conditions=("sun_glare",), condition_laps=1, latency_ms=10.0, seed=3)


def _comparable(results):
    out = []
    for kind, setup, result in results:
        d = result.to_dict()
        for key in MEASURED:
            d.pop(key)
        out.append((kind, setup, d))
    return out


def test_local_cluster_results_equal_the_local_run() -> None:
    plan = _plan()
    local = run_study(plan, processes=1)
    assert [(k, s) for k, s, _ in local] == [(k, s) for k, s, _ in plan_jobs(plan)]  # plan order
    done = []
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        assert len(cluster.workers) == 2
        # The scheduler's tcp:// address, as `lanefollow study --scheduler` passes it.
        remote = run_study(plan, scheduler=cluster.scheduler_address, progress=lambda n, total: done.append((n, total)))
    assert done == [(1, 2), (2, 2)]
    assert _comparable(remote) == _comparable(local)
    assert local[0][2].laps == 1 and local[0][2].to_dict()["laps_completed"] in (0, 1)


def test_workers_raise_the_heap_thresholds(monkeypatch) -> None:
    """Every worker (pool or Dask) runs _worker_init, which keeps large arrays on the heap (Dask's nanny sets
    MALLOC_TRIM_THRESHOLD_, which otherwise made each image an mmap) and runs on a Dask worker."""
    from lane_following.evaluation import study

    calls = []
    monkeypatch.setattr(study, "keep_large_allocations_on_the_heap", lambda: calls.append(1) or True)
    study._worker_init()
    assert calls == [1]
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None)
    with cluster, distributed.Client(cluster) as client:
        assert list(client.run(study._worker_init).values()) == [None]
