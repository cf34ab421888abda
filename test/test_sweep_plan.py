"""Plans: stable identities and seeds (the same on any machine and process), sample designs,
axes written into the experiment as the core reads them back."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ur5_smfc.core.experiment import build_experiment, experiment_from_dict
from ur5_smfc.core.trajectory import trajectory_from_config
from ur5_smfc.sweep.axes import AXES, axis_values_of
from ur5_smfc.sweep.plan import derived_seed, plan_runs, run_id_of, scaled_sample
from ur5_smfc.sweep.sampling import (
    canonical_json,
    latin_hypercube_unit_points,
    random_unit_points,
    stable_seed,
    stable_uniform,
)
from ur5_smfc.sweep.spec import SampledAxis, load_sweep, sweep_from_dict

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "config" / "experiments"
SWEEPS = ROOT / "config" / "sweeps"


def _spec(tmp_path: Path, axes: dict[str, Any], **extra: Any):
    raw = {"name": "t", "base": str(EXPERIMENTS / "default.yaml"), "duration_s": 0.05,
           "laws": {"smfc": str(EXPERIMENTS / "default.yaml"), "smc": str(EXPERIMENTS / "smc.yaml"),
                    "pd": str(EXPERIMENTS / "pd.yaml")},
           "axes": axes, **extra}
    return sweep_from_dict(raw, tmp_path / "s.yaml")


def test_canonical_json_ignores_key_order_and_refuses_nan() -> None:
    assert canonical_json({"b": 1, "a": [0.1, 2]}) == canonical_json({"a": [0.1, 2], "b": 1}) == '{"a":[0.1,2],"b":1}'
    with pytest.raises(ValueError):
        canonical_json({"a": math.nan})


def test_stable_draws_are_uniform_in_the_unit_interval() -> None:
    u = np.array([stable_uniform("t", i) for i in range(4000)])
    assert np.all((u >= 0.0) & (u < 1.0))
    assert abs(u.mean() - 0.5) < 0.02 and abs(u.var() - 1 / 12) < 0.01  # 4000 draws: sigma 0.0046, 0.0013
    assert stable_uniform("t", 1) == stable_uniform("t", 1) != stable_uniform("t", 2)
    assert all(0 <= stable_seed(i) < 2**31 for i in range(100))


def test_latin_hypercube_has_one_point_in_every_stratum_of_every_axis() -> None:
    n = 37
    points = latin_hypercube_unit_points(5, n, ["a", "b", "c"])
    for name in "abc":
        strata = sorted(int(math.floor(p[name] * n)) for p in points)
        assert strata == list(range(n))
    assert latin_hypercube_unit_points(5, n, ["a"])[3]["a"] == points[3]["a"]
    assert latin_hypercube_unit_points(6, n, ["a"])[3]["a"] != points[3]["a"]


def test_random_points_depend_on_the_seed_only() -> None:
    a, b = random_unit_points(1, 10, ["x"]), random_unit_points(1, 10, ["x"])
    assert a == b and a != random_unit_points(2, 10, ["x"])


def test_sampled_integers_are_equally_likely_and_reals_stay_in_range() -> None:
    delay = SampledAxis("delay_periods", 0, 3)
    values = [scaled_sample(delay, (k + 0.5) / 400) for k in range(400)]
    assert [values.count(v) for v in range(4)] == [100, 100, 100, 100]
    payload = SampledAxis("payload_kg", 0.0, 5.0)
    assert scaled_sample(payload, 0.0) == 0.0
    assert scaled_sample(payload, math.nextafter(1.0, 0.0)) == 5.0
    assert scaled_sample(payload, 0.123456789) == pytest.approx(0.617284, abs=1e-12)


def test_the_plan_crosses_the_grid_with_the_samples_laws_fastest(tmp_path: Path) -> None:
    spec = _spec(tmp_path, {"friction_scale": {"low": 0.0, "high": 2.0}, "law": ["smfc", "smc", "pd"]},
                 sampling={"method": "latin_hypercube", "samples": 4, "seed": 3})
    runs = plan_runs(spec)
    assert len(runs) == 12 and [r.index for r in runs] == list(range(12))
    assert [r.params["law"] for r in runs[:3]] == ["smfc", "smc", "pd"]
    # the laws of one point share its friction and its derived model-error seed
    for i in range(0, 12, 3):
        point = runs[i:i + 3]
        assert len({r.params["friction_scale"] for r in point}) == 1
        assert len({r.params["uncertainty_seed"] for r in point}) == 1
        assert all(r.seed_derived for r in point)
    assert len({r.params["uncertainty_seed"] for r in runs}) == 4
    assert len({r.run_id for r in runs}) == 12


def test_an_explicit_seed_axis_is_used_as_given(tmp_path: Path) -> None:
    runs = plan_runs(_spec(tmp_path, {"uncertainty_seed": [0, 7]}))
    assert [r.experiment["uncertainty"]["seed"] for r in runs] == [0, 7]
    assert not any(r.seed_derived for r in runs)


def test_derived_seed_leaves_the_law_out() -> None:
    a = derived_seed({"law": "smfc", "payload_kg": 1.0})
    assert a == derived_seed({"law": "pd", "payload_kg": 1.0}) != derived_seed({"law": "pd", "payload_kg": 1.5})


def test_run_identity_follows_the_experiment_not_its_name(tmp_path: Path) -> None:
    run = plan_runs(_spec(tmp_path, {"payload_kg": [1.0]}))[0]
    exp = dict(run.experiment)
    assert run_id_of({**exp, "name": "other"}) == run.run_id
    assert run_id_of({**exp, "dt_s": 0.002}) != run.run_id
    changed = plan_runs(_spec(tmp_path, {"payload_kg": [1.0]}, fixed={"plant": {"substeps": 2}}))[0]
    assert changed.run_id != run.run_id


@pytest.mark.stack
def test_the_plan_is_the_same_in_another_process_with_another_hash_seed() -> None:
    code = ("import json, sys; from ur5_smfc.sweep.spec import load_sweep; from ur5_smfc.sweep.plan import plan_runs; "
            "runs = plan_runs(load_sweep(sys.argv[1])); "
            "print(json.dumps([[r.run_id, r.params['uncertainty_seed'], r.params['payload_kg']] for r in runs[:50]]))")
    outputs = []
    for hash_seed in ("1", "2"):
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        done = subprocess.run([sys.executable, "-c", code, str(SWEEPS / "robustness.yaml")], env=env,
                              capture_output=True, text=True, timeout=120, check=True)
        outputs.append(json.loads(done.stdout))
    here = [[r.run_id, r.params["uncertainty_seed"], r.params["payload_kg"]]
            for r in plan_runs(load_sweep(SWEEPS / "robustness.yaml"))[:50]]
    assert outputs[0] == outputs[1] == here


def test_every_axis_reads_back_what_it_wrote(tmp_path: Path) -> None:
    values = {"law": "pd", "max_relative_error": 0.25, "uncertainty_seed": 11, "friction_scale": 1.5,
              "payload_kg": 2.5, "delay_periods": 2, "radius_m": 0.08, "angular_rate_rad_s": 0.9}
    runs = plan_runs(_spec(tmp_path, {k: [v] for k, v in values.items()}))
    read = axis_values_of(runs[0].experiment)
    assert read == values
    exp = build_experiment(experiment_from_dict(runs[0].experiment))
    assert exp.plant.model.payload is not None and exp.plant.model.payload.mass_kg == 2.5
    assert exp.simulation.delay_periods == 2
    assert exp.nominal.max_relative_error == 0.25


def test_axes_not_swept_read_the_defaults(tmp_path: Path) -> None:
    run = plan_runs(_spec(tmp_path, {"law": ["smc"]}))[0]
    read = axis_values_of(run.experiment)
    assert (read["friction_scale"], read["payload_kg"], read["delay_periods"]) == (1.0, 0.0, 0)
    assert (read["radius_m"], read["angular_rate_rad_s"], read["max_relative_error"]) == (0.1, 1.26, 0.1)
    linear = experiment_from_dict({"trajectory": {"kind": "paper_1"}}).to_dict()
    assert math.isnan(axis_values_of(linear)["radius_m"])
    assert set(read) == set(AXES)


def test_the_angular_rate_writes_paper_2_out_as_its_helix(tmp_path: Path) -> None:
    run = plan_runs(_spec(tmp_path, {"angular_rate_rad_s": [1.26]}))[0]
    traj = run.experiment["trajectory"]
    assert traj["kind"] == "helix" and traj["angular_rate_rad_s"] == 1.26
    helix = trajectory_from_config(traj)
    paper = trajectory_from_config({"kind": "paper_2", "radius_m": 0.1, "duration_s": 0.05})
    for t in (0.0, 0.02, 0.05):
        np.testing.assert_allclose(helix.pose(t), paper.pose(t), rtol=0, atol=1e-15)
