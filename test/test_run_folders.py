"""One output folder per experiment, law and mode (issue 31, item 2), the domain a run is
told to use, and the console wording of ``run_experiment.py`` (item 7).

Unit tests check the folder rule, ``run_experiment.py --print-out-dir`` and the printed
lines from summaries; one stack test runs ``run.sh`` twice on a short experiment, the
second with ``--law smc``, and finds both runs in place.
"""

from __future__ import annotations

import importlib.util
import itertools
import json
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest
import yaml

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.launch.errors import DomainUnavailableError
from ur5_smfc.launch.experiment_run import RunOptions, lease_domain, run_folder_name
from ur5_smfc.progress import progress_unit

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "run_experiment.py"
DEFAULT = ROOT / "config" / "experiments" / "default.yaml"
RUN_SH_DEADLINE_S = 300.0


def _load_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("run_experiment_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def script() -> ModuleType:
    """scripts/run_experiment.py as a module (nothing started)."""
    return _load_script()


def test_each_experiment_law_and_mode_has_a_folder_of_its_own() -> None:
    assert run_folder_name("default", "smc", "lockstep") == "default_smc_lockstep"
    assert run_folder_name("default", "smfc", "realtime") == "default_smfc_realtime"
    names = {run_folder_name(e, law, mode) for e, law, mode in
             itertools.product(("default", "trajectory1", "real_arm"), ("smfc", "smc", "pd"), ("lockstep", "realtime"))}
    assert len(names) == 18
    # an underscore or a space in the experiment's name cannot make two runs share a folder
    assert run_folder_name("a_smc", "pd", "lockstep") != run_folder_name("a", "smc", "lockstep")
    assert run_folder_name("my run_1", "pd", "lockstep") == "my-run-1_pd_lockstep"


@pytest.mark.parametrize(("experiment", "law", "mode"), [("", "smfc", "lockstep"), ("..", "smfc", "lockstep"),
                                                         ("x", "lqr", "lockstep"), ("x", "smfc", "virtual")])
def test_a_folder_name_needs_a_name_a_known_law_and_mode(experiment: str, law: str, mode: str) -> None:
    with pytest.raises(ConfigurationError):
        run_folder_name(experiment, law, mode)


@pytest.mark.parametrize(("args", "expected"), [
    ([], "out/default_smfc_lockstep"),
    (["--law", "smc"], "out/default_smc_lockstep"),
    (["--mode", "realtime"], "out/default_smfc_realtime"),
    (["--law", "pd", "--mode", "realtime", "--out-root", "elsewhere"], "elsewhere/default_pd_realtime"),
    (["--out", "mine"], "mine"),
])
def test_run_experiment_without_out_writes_the_folder_of_its_experiment_law_and_mode(
    script: ModuleType, capsys: pytest.CaptureFixture[str], args: list[str], expected: str
) -> None:
    assert script.main(["--config", str(DEFAULT), *args, "--print-out-dir"]) == 0
    assert capsys.readouterr().out.strip() == expected


def test_run_experiment_refuses_a_domain_id_out_of_range(script: ModuleType, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        script.main(["--config", str(DEFAULT), "--domain-id", "233", "--print-out-dir"])
    assert exit_info.value.code == 2
    assert "233 is not a ROS domain id in 0..232" in capsys.readouterr().err
    with pytest.raises(ConfigurationError):
        RunOptions(domain_id=-1)


def test_a_chosen_domain_is_leased_and_refused_while_another_run_holds_it() -> None:
    with acquire_domain() as held:
        with pytest.raises(DomainUnavailableError, match=f"ROS domain {held.domain_id} is in use by another run"):
            lease_domain(held.domain_id)
        domain_id = held.domain_id
    with lease_domain(domain_id) as mine:
        assert mine.domain_id == domain_id and mine.held


def _realtime_summary(samples: int, planned: int, overruns: int) -> dict:
    return {"mode": "realtime", "steps_planned": planned, "metrics": {"steps": {"samples": samples}},
            "hardware_final": {"overrun_periods": str(overruns)}}


def test_the_states_line_says_overrun_periods_are_the_arms_own_not_data_loss(script: ModuleType) -> None:
    line = script.states_line(_realtime_summary(4974, 4987, 13))
    assert line.startswith("4974 of 4987 periods; 13 without a state are the arm's own overrun periods")
    assert "not data loss" in line and "more without a state" not in line
    line = script.states_line(_realtime_summary(4970, 4987, 13))
    assert "13 without a state are the arm's own" in line and "4 more without a state" in line
    lockstep = {"mode": "lockstep", "steps_planned": 4987, "metrics": {"steps": {"samples": 4987}}}
    assert script.states_line(lockstep) == "4987 of 4987 periods"
    assert "overrun" not in script.states_line({**lockstep, "metrics": {"steps": {"samples": 4000}}})


def test_no_infinite_or_undefined_ratio_is_printed(script: ModuleType) -> None:
    for ratio in (float("inf"), float("nan"), None):
        text = script._ratio_text(ratio)
        assert "inf" not in text and "nan" not in text and "None" not in text and "=" not in text
    assert script._ratio_text(0.0312) == "stack / loop = 0.03"


def test_the_progress_bar_says_simulated_only_in_lockstep() -> None:
    assert progress_unit("lockstep") == "s simulated"
    assert "simulated" not in progress_unit("realtime") and "wall-clock" in progress_unit("realtime")


def _run_sh(*args: str, out_root: Path, log: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "OUT"}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    with log.open("w") as f:
        proc = subprocess.run(["bash", str(ROOT / "run.sh"), "--out-root", str(out_root), *args],
                              cwd=ROOT, env=env, stdout=f, stderr=subprocess.STDOUT, text=True,
                              stdin=subprocess.DEVNULL, timeout=RUN_SH_DEADLINE_S)
    return proc


@pytest.mark.stack
def test_run_sh_with_another_law_leaves_the_first_run_in_place(tmp_path: Path) -> None:
    config = tmp_path / "short.yaml"
    config.write_text(yaml.safe_dump({"name": "short", "trajectory": {"kind": "paper_2", "radius_m": 0.1,
                                                                      "duration_s": 0.2}}))
    out = tmp_path / "out"
    first = _run_sh("--config", str(config), out_root=out, log=tmp_path / "first.log")
    assert first.returncode == 0, (tmp_path / "first.log").read_text()
    smfc = out / "short_smfc_lockstep"
    before = (smfc / "summary.json").read_bytes()
    second = _run_sh("--config", str(config), "--law", "smc", out_root=out, log=tmp_path / "second.log")
    assert second.returncode == 0, (tmp_path / "second.log").read_text()
    assert sorted(p.name for p in out.iterdir()) == ["short_smc_lockstep", "short_smfc_lockstep"]
    assert (smfc / "summary.json").read_bytes() == before
    for folder, law in ((smfc, "smfc"), (out / "short_smc_lockstep", "smc")):
        summary = json.loads((folder / "summary.json").read_text())
        assert (summary["law"], summary["mode"]) == (law, "lockstep")
        assert (folder / "bag" / "metadata.yaml").is_file()
        report = (folder / "analysis" / "report.md").read_text()
        assert report.startswith(f"# Run `{folder.name}`: experiment short, law {law}, lockstep")
    assert f"ROS domain " in (tmp_path / "second.log").read_text()
