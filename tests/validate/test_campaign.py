"""Monte Carlo back-ends give the same table for the same seeds: serial == process pool == Dask."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from heliid.errors import HeliidError
from heliid.validate.campaign import run_campaign


def noisy_first_order(case: dict) -> dict:
    """A stand-in flight: x' = a x + w (white noise from the case's seed), Euler steps; rms and peak."""
    rng = np.random.default_rng(case["seed"])
    a = -1.0 - 0.1 * case["sample"]
    x, xs = 0.0, []
    for w in rng.standard_normal(2000):
        x += 0.01 * (a * x) + 0.1 * w
        xs.append(x)
    xs = np.array(xs)
    return {"rms": float(np.sqrt(np.mean(xs**2))), "peak": float(np.max(np.abs(xs)))}


CASES = [{"sample": s, "seed": 100 + 7 * s + k} for s in range(3) for k in range(4)]


def test_serial_equals_process_pool():
    serial = run_campaign(CASES, noisy_first_order)
    pool = run_campaign(CASES, noisy_first_order, backend="process", workers=2)
    assert len(serial) == 12 and list(serial["case"]) == list(range(12))
    pd.testing.assert_frame_equal(serial, pool)


@pytest.mark.slow
def test_serial_equals_dask_local_cluster():
    serial = run_campaign(CASES, noisy_first_order)
    threads = run_campaign(CASES, noisy_first_order, backend="dask", workers=2, dask_processes=False)
    pd.testing.assert_frame_equal(serial, threads)
    procs = run_campaign(CASES, noisy_first_order, backend="dask", workers=1, chunk_size=5)
    pd.testing.assert_frame_equal(serial, procs)


def test_dask_on_an_existing_scheduler_address():
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cl:
        got = run_campaign(CASES[:4], noisy_first_order, backend="dask", address=cl.scheduler_address)
    pd.testing.assert_frame_equal(run_campaign(CASES[:4], noisy_first_order), got)


def test_different_seeds_give_different_results_and_progress_reaches_one():
    seen = []
    a = run_campaign(CASES[:2], noisy_first_order, progress=seen.append)
    assert a["rms"][0] != a["rms"][1]
    assert seen[-1] == 1.0


def test_bad_backend_and_unreachable_scheduler_are_user_errors():
    with pytest.raises(HeliidError, match="back-end"):
        run_campaign(CASES, noisy_first_order, backend="mpi")
    with pytest.raises(HeliidError, match="scheduler"):
        run_campaign(CASES[:1], noisy_first_order, backend="dask", address="tcp://127.0.0.1:1",
                     connect_timeout_s=1.0)


@pytest.mark.slow
def test_nonlinear_flights_serial_equals_process_pool_equals_dask():
    """Real short simulator flights (perturbed helicopters x wind seeds) on every back-end."""
    pytest.importorskip("heliid.sim")
    from heliid.validate.montecarlo import fly_cases, make_cases

    cases = make_cases({"stab": "stabilizer"}, "one_minus_cos_gust", 4, seed=5, duration_s=6.0, n_seeds=2)
    serial = run_campaign(cases, fly_cases, batched=True, chunk_size=2)
    assert serial["sample"].tolist() == [0, 0, 1, 1] and serial["seed"].nunique() == 4
    assert not serial["failed"].any() and serial["pos_h_rms_cm"].nunique() == 4
    pool = run_campaign(cases, fly_cases, batched=True, backend="process", workers=2, chunk_size=2)
    pd.testing.assert_frame_equal(serial, pool)
    dask = run_campaign(cases, fly_cases, batched=True, backend="dask", workers=1, chunk_size=2)
    pd.testing.assert_frame_equal(serial, dask)
