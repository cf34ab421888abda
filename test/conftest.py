"""Shared fixtures of the test suite."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.robot import robot_parameters

_RECORDED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ur5_recorded"


@pytest.fixture(scope="session")
def recorded_data_dir() -> Path:
    """``../shared/data/ur5_recorded`` beside the repository; skips the test where absent."""
    if not any(_RECORDED.glob("*/log_q_actual.csv")):
        pytest.skip(f"recorded UR5 data not found at {_RECORDED}")
    return _RECORDED


#: The short lockstep run that the read-only checks of a run's summary and bag share: another
#: parameter set than the default's, so that the URDF is seen to follow the experiment.
SHORT_RUN = {"name": "short", "robot": {"parameter_set": "ur5_cb3"},
             "trajectory": {"kind": "paper_2", "radius_m": 0.1, "duration_s": 0.3}}


@pytest.fixture(scope="session")
def short_lockstep_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path, dict]:
    """(the experiment as a dict, its output directory, its summary): :data:`SHORT_RUN` run
    once through the five node processes in lockstep and analysed, for every test that only
    reads it (test_stack, test_stack_bag_contents)."""
    from ur5_smfc.core.experiment import experiment_from_dict
    from ur5_smfc.launch.experiment_run import RunOptions
    from ur5_smfc.stack_run import run_and_analyse

    out = tmp_path_factory.mktemp("short_lockstep")
    summary = run_and_analyse(experiment_from_dict(SHORT_RUN), out, RunOptions(mode="lockstep"))
    return SHORT_RUN, out, summary


@pytest.fixture(scope="session")
def paper_model() -> Ur5Model:
    """The UR5 with the paper's DH set (eq. 6) and Kufieta's Model C inertias."""
    return Ur5Model(robot_parameters("paper"))


@pytest.fixture(scope="session")
def kufieta_model() -> Ur5Model:
    """The UR5 with Kufieta's Model C kinematics and inertias."""
    return Ur5Model(robot_parameters("kufieta_model_c"))


@pytest.fixture()
def rng() -> np.random.Generator:
    """A fixed-seed generator, fresh for each test."""
    return np.random.default_rng(20221)


# --------------------------------------------------------------------------------------------
# Tiers (README, "Tests"): every test is in exactly one, chosen by marker.
#   unit      in process: no DDS, no child process; the default for a test that names no tier;
#   stack     processes (node processes on DDS, the command-line programs) in lockstep or
#             virtual time: deterministic;
#   realtime  on the wall clock: judged only against a baseline measured beside it.
# A unit test that starts DDS (rclpy.init) or a process fails and says to mark it.

TIERS = ("unit", "stack", "realtime")


#: Modules whose tests share a session fixture, run by one worker under ``--dist loadgroup``.
SHARED_RUN_MODULES = {"test_stack": "short_lockstep_run", "test_stack_bag_contents": "short_lockstep_run"}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Give each test its tier: the one it is marked with, else ``unit``; two is an error.
    A process test's xdist group is its module (or the run it shares), so that the workers
    (``test.sh``: ``-n 3 --dist loadgroup`` for the stack tier) start each module's processes once."""
    for item in items:
        marked = [t for t in TIERS if item.get_closest_marker(t) is not None]
        if len(marked) > 1:
            raise pytest.UsageError(f"{item.nodeid} is marked with the tiers {marked}: give it one")
        if not marked:
            item.add_marker(pytest.mark.unit)
        elif item.get_closest_marker("xdist_group") is None:
            module = item.module.__name__ if item.module is not None else item.nodeid
            item.add_marker(pytest.mark.xdist_group(SHARED_RUN_MODULES.get(module, module)))


@pytest.fixture(autouse=True)
def _unit_tier_starts_no_dds(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    """A ``unit`` test that initializes rclpy or starts a process fails, naming the tier it
    belongs to (so ``-m unit`` stays in one process and never touches DDS)."""
    if request.node.get_closest_marker("unit") is None:
        return

    def refuse(*_args: object, **_kwargs: object) -> None:
        raise RuntimeError(f"{request.node.nodeid} starts DDS or a process: mark it "
                           "@pytest.mark.stack (lockstep, virtual time) or @pytest.mark.realtime")

    import subprocess

    import rclpy.context

    monkeypatch.setattr(rclpy.context.Context, "init", refuse)
    monkeypatch.setattr(subprocess.Popen, "__init__", refuse)
