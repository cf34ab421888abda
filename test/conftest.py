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
