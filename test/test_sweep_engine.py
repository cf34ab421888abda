"""The engines: the in-process path, a Dask LocalCluster and an existing cluster (a
scheduler and two workers started as processes on loopback) give identical results; runs
match the core's simulate; failures are recorded; a rerun resumes."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Any

import pytest

from ur5_smfc.core.experiment import experiment_from_dict
from ur5_smfc.core.simulation import simulate
from ur5_smfc.experiment_file import load_experiment
from ur5_smfc.sweep.cluster import MiniCluster, listening_sockets
from ur5_smfc.sweep.engine import EngineOptions, execute
from ur5_smfc.sweep.plan import plan_runs
from ur5_smfc.sweep.spec import load_sweep, sweep_from_dict
from ur5_smfc.sweep.store import RunStore
from ur5_smfc.sweep.worker import RunTask, run_task

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "config" / "experiments"
SMOKE = ROOT / "config" / "sweeps" / "smoke.yaml"
#: What depends on the machine, not on the run.
TIMING = ("wall_time_s", "sim_wall_time_s", "worker")


def _results(records: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {k: {c: v for c, v in r.items() if c not in TIMING} for k, r in records.items()}


@pytest.fixture(scope="module")
def smoke_runs():
    return plan_runs(load_sweep(SMOKE))


@pytest.fixture(scope="module")
def local_records(smoke_runs, tmp_path_factory) -> dict[str, dict[str, Any]]:
    outcome = execute(smoke_runs, RunStore(tmp_path_factory.mktemp("local")), EngineOptions(workers=0))
    assert outcome.ran == 8 and outcome.engine == "in process (no Dask)" and not outcome.interrupted
    return outcome.records


def test_runs_are_the_cores_simulate(smoke_runs, local_records) -> None:
    for run in smoke_runs[:2]:
        result = simulate(experiment_from_dict(run.experiment))
        record = local_records[run.run_id]
        assert record["status"] == "ok" and record["steps"] == 201
        assert record["E_p_m"] == result.metrics().position_error_m
        assert record["E_o"] == result.metrics().orientation_error
        assert record["saturated_steps"] == result.arm_counts["saturated_steps"]


def test_a_seed_axis_reproduces_the_experiment_file_with_that_seed(tmp_path: Path) -> None:
    spec = sweep_from_dict({"name": "t", "base": str(EXPERIMENTS / "default.yaml"), "duration_s": 0.1,
                            "axes": {"uncertainty_seed": [3]}}, tmp_path / "s.yaml")
    record = execute(plan_runs(spec), RunStore(tmp_path / "out"), EngineOptions(workers=0)).records
    base = load_experiment(EXPERIMENTS / "default.yaml")
    config = base.with_changes(uncertainty={**base.section("uncertainty"), "seed": 3},
                               trajectory={**base.section("trajectory"), "duration_s": 0.1})
    assert next(iter(record.values()))["E_p_m"] == simulate(config).metrics().position_error_m


def test_failures_are_recorded_not_raised(tmp_path: Path) -> None:
    spec = sweep_from_dict({"name": "t", "base": str(EXPERIMENTS / "default.yaml"), "duration_s": 0.1,
                            "axes": {"radius_m": [0.1, 0.9]}}, tmp_path / "s.yaml")
    outcome = execute(plan_runs(spec), RunStore(tmp_path / "out"), EngineOptions(workers=0))
    by_radius = {r["radius_m"]: r for r in outcome.records.values()}
    assert by_radius[0.1]["status"] == "ok"
    far = by_radius[0.9]
    assert far["status"] == "infeasible" and "out of reach" in far["error"]
    assert math.isnan(far["E_p_m"]) and far["steps"] == 0
    broken = run_task(RunTask("00", {"trajectory": {"kind": "spiral"}}))
    assert broken["status"] == "error" and broken["error"].startswith("ConfigurationError: trajectory.kind='spiral'")


def test_a_rerun_skips_what_is_recorded(smoke_runs, tmp_path: Path) -> None:
    store = RunStore(tmp_path)
    first = execute(smoke_runs[:3], store, EngineOptions(workers=0))
    assert (first.skipped, first.ran) == (0, 3)
    seen: list[int] = []
    second = execute(smoke_runs, store, EngineOptions(workers=0), progress=lambda p: seen.append(p.done))
    assert (second.skipped, second.ran) == (3, 5) and seen == [3, 4, 5, 6, 7, 8]
    assert set(second.records) == {r.run_id for r in smoke_runs}
    assert _results({k: first.records[k] for k in first.records}) == _results(
        {k: second.records[k] for k in first.records})
    # a recorded error is kept unless asked to retry it
    record = dict(second.records[smoke_runs[0].run_id], status="error", error="RuntimeError: injected")
    store.write(record)
    assert execute(smoke_runs, store, EngineOptions(workers=0)).ran == 0
    retried = execute(smoke_runs, store, EngineOptions(workers=0), retry_failed=True)
    assert retried.ran == 1 and retried.records[smoke_runs[0].run_id]["status"] == "ok"


def test_engine_options_are_checked() -> None:
    with pytest.raises(ValueError, match="workers=-1"):
        EngineOptions(workers=-1)
    with pytest.raises(ValueError, match="window_per_thread=0"):
        EngineOptions(window_per_thread=0)


@pytest.mark.stack
def test_local_cluster_gives_the_in_process_results(smoke_runs, local_records, tmp_path: Path) -> None:
    sockets: set[tuple[int, str, int]] = set()
    outcome = execute(smoke_runs, RunStore(tmp_path), EngineOptions(workers=2),
                      progress=lambda p: sockets.update(listening_sockets([os.getpid()])))
    assert outcome.engine.startswith("Dask LocalCluster: 2 worker processes on 127.0.0.1")
    # the scheduler (in this process) and both workers (its children) listen on loopback only
    assert len({pid for pid, _, _ in sockets}) >= 3 and {ip for _, ip, _ in sockets} == {"127.0.0.1"}, sockets
    assert len({r["worker"] for r in outcome.records.values()} - {local_records[k]["worker"] for k in local_records}) >= 1
    assert _results(outcome.records) == _results(local_records)


@pytest.mark.stack
def test_an_existing_cluster_on_loopback_gives_the_same_results(smoke_runs, local_records, tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    from distributed import Client

    with MiniCluster(workers=2) as cluster:
        sockets = listening_sockets(cluster.pids())
        assert sockets and all(ip == "127.0.0.1" for _, ip, _ in sockets), sockets
        outcome = execute(smoke_runs, RunStore(tmp_path / "a"), EngineOptions(scheduler_address=cluster.address))
        assert outcome.engine.startswith(f"Dask scheduler {cluster.address}")
        assert _results(outcome.records) == _results(local_records)
        assert len({r["worker"] for r in outcome.records.values()}) == 2
        monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", cluster.address)
        again = execute(smoke_runs[:2], RunStore(tmp_path / "b"), EngineOptions())
        assert again.engine.startswith(f"Dask scheduler {cluster.address}") and again.ran == 2
        with Client(cluster.address, timeout="30s") as client:
            assert set(client.run(lambda: "rclpy" in sys.modules).values()) == {False}
        pids = cluster.pids()
    import psutil

    assert not any(psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE for p in pids)
