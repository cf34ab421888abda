"""`ros2 run` compatibility: ur5_smfc built by colcon into the ament layout, the stack run from it.

ros2cli is not among the PyPI wheels, so what ``ros2 run ur5_smfc <node>`` does is checked
step by step (``ur5_smfc.launch.ament_install``): the install prefix found through the
ament resource index of the sourced ``local_setup.sh`` (cross-checked with
``ament_index_python``), the executables under ``<prefix>/lib/ur5_smfc/``, and the stack
started from exactly those executables.

colcon comes with the test extras (``pip install -e .[test]``, what ``test.sh`` does); in a
venv without it the tests install the pinned colcon packages into a temporary directory,
and skip only when that fails for want of a network.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from packaging.requirements import Requirement

from ur5_smfc.core.experiment import experiment_from_dict
from ur5_smfc.launch.ament_install import (
    COLCON_REQUIREMENTS,
    PACKAGE,
    AmentInstall,
    AmentInstallError,
    check_layout,
    colcon_available,
    colcon_build,
    expected_node_executables,
    module_origin,
    package_executables,
    package_prefix,
    source_tree,
    sourced_environment,
)
from ur5_smfc.launch.experiment_run import NODES, RunOptions
from ur5_smfc.stack_run import run_and_analyse

SHORT = {"name": "ament_short", "trajectory": {"kind": "paper_2", "radius_m": 0.1, "duration_s": 0.3}}
NODE_MODULES = {  # executable -> module of its main (setup.py entry points)
    "ur5_hardware": "hardware",
    "trajectory_publisher": "trajectory_publisher",
    "ekf_ik": "ekf_ik",
    "smfc_controller": "controller",
    "bag_recorder": "bag_recorder",
}
_NO_NETWORK = re.compile(
    r"NewConnectionError|Failed to establish a new connection|Temporary failure in name resolution|"
    r"Name or service not known|Network is unreachable|No route to host|ProxyError|ConnectTimeout|"
    r"Connection refused|timed out",
    re.IGNORECASE,
)


# --------------------------------------------------------------------------- fast checks
def _test_extras_of_setup_py() -> list[str]:
    tree = ast.parse((source_tree() / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "extras_require":
            return list(ast.literal_eval(node.value)["test"])
    raise AssertionError("setup.py has no extras_require")


def test_colcon_pins_are_the_test_extras_of_setup_py() -> None:
    extras = {Requirement(r).name: str(Requirement(r).specifier) for r in _test_extras_of_setup_py()}
    for text in COLCON_REQUIREMENTS:
        req = Requirement(text)
        assert extras.get(req.name) == str(req.specifier), (req.name, extras)


def _write_script(path: Path, text: str, mode: int = 0o755) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(mode)


def _complete_fake_prefix(prefix: Path, source: Path) -> None:
    """A hand-made prefix with everything check_layout looks for."""
    (prefix / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (prefix / "share/ament_index/resource_index/packages" / PACKAGE).write_text("")
    (prefix / "share" / PACKAGE).mkdir(parents=True)
    (prefix / "share" / PACKAGE / "package.xml").write_bytes((source / "package.xml").read_bytes())
    for rel in sorted(source.glob("config/*.yaml")) + sorted(source.glob("config/experiments/*.yaml")):
        target = prefix / "share" / PACKAGE / rel.relative_to(source)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(rel.read_bytes())
    for name in expected_node_executables():
        _write_script(prefix / "lib" / PACKAGE / name, f"#!{sys.executable}\n")
    _write_script(prefix / "lib/python3.11/site-packages" / PACKAGE / "__init__.py", "", 0o644)


def test_check_layout_accepts_a_complete_prefix_and_names_every_missing_piece(tmp_path: Path) -> None:
    source = source_tree()
    empty = check_layout(tmp_path / "nothing", source)
    assert any("ament index marker" in p for p in empty)
    assert any("package.xml missing" in p for p in empty)
    assert any("site-packages" in p for p in empty)
    for name in expected_node_executables():
        assert any(f"lib/{PACKAGE}/{name} missing" in p for p in empty), (name, empty)

    prefix = tmp_path / "prefix"
    _complete_fake_prefix(prefix, source)
    assert check_layout(prefix, source) == []

    (prefix / "lib" / PACKAGE / "ekf_ik").chmod(0o644)  # not executable: ros2 run cannot see it
    _write_script(prefix / "lib" / PACKAGE / "ur5_hardware", "import sys\n")  # no #! line
    _write_script(prefix / "lib" / PACKAGE / "bag_recorder", "#!/nonexistent/python3\n")
    (prefix / "share" / PACKAGE / "package.xml").write_text("<package/>")
    problems = check_layout(prefix, source)
    assert any("ekf_ik missing or not executable" in p for p in problems)
    assert any("ur5_hardware has no #! line" in p for p in problems)
    assert any("/nonexistent/python3" in p for p in problems)
    assert any("package.xml differs" in p for p in problems)
    assert len(problems) == 4, problems


def test_check_layout_compares_the_config_files(tmp_path: Path) -> None:
    source = tmp_path / "src"
    (source / "config/experiments").mkdir(parents=True)
    (source / "package.xml").write_text("<package/>")
    (source / "config/node.yaml").write_text("a: 1\n")
    (source / "config/experiments/e.yaml").write_text("b: 2\n")
    prefix = tmp_path / "prefix"
    _complete_fake_prefix(prefix, source)
    assert check_layout(prefix, source) == []
    (prefix / "share" / PACKAGE / "config/node.yaml").write_text("a: 2\n")
    (prefix / "share" / PACKAGE / "config/experiments/e.yaml").unlink()
    problems = check_layout(prefix, source)
    assert sorted(problems) == sorted(
        [
            f"{prefix}/share/{PACKAGE}/config/node.yaml differs from config/node.yaml",
            f"{prefix}/share/{PACKAGE}/config/experiments/e.yaml missing (from config/experiments/e.yaml)",
        ]
    )


def test_package_prefix_follows_ament_prefix_path_order(tmp_path: Path) -> None:
    first, second, unrelated = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for prefix in (first, second):
        (prefix / "share/ament_index/resource_index/packages").mkdir(parents=True)
        (prefix / "share/ament_index/resource_index/packages" / PACKAGE).write_text("")
    unrelated.mkdir()
    env = {"AMENT_PREFIX_PATH": os.pathsep.join(map(str, (unrelated, second, first)))}
    assert package_prefix(PACKAGE, env) == second
    with pytest.raises(AmentInstallError, match="not found in the ament index"):
        package_prefix("other_package", env)
    with pytest.raises(AmentInstallError, match="AMENT_PREFIX_PATH is not set"):
        package_prefix(PACKAGE, {})


def test_package_executables_lists_executable_files_only(tmp_path: Path) -> None:
    lib = tmp_path / "lib" / PACKAGE
    _write_script(lib / "node_a", "#!/bin/sh\n")
    _write_script(lib / "data.txt", "x", 0o644)
    _write_script(lib / ".hidden" / "node_b", "#!/bin/sh\n")
    _write_script(lib / "sub" / "node_c", "#!/bin/sh\n")
    assert package_executables(tmp_path) == {"node_a": lib / "node_a", "sub/node_c": lib / "sub" / "node_c"}
    assert package_executables(tmp_path / "missing") == {}


def test_sourced_environment_needs_a_colcon_install_base(tmp_path: Path) -> None:
    with pytest.raises(AmentInstallError, match="not a colcon install base"):
        sourced_environment(tmp_path)


# --------------------------------------------------------------------------- colcon build
@pytest.fixture(scope="module")
def colcon_pythonpath(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Nothing when the venv has colcon (the test extras); else a temporary install of it."""
    if colcon_available():
        return []
    target = tmp_path_factory.mktemp("colcon-tools")
    done = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
         "--target", str(target), *COLCON_REQUIREMENTS],
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=300, check=False,
    )
    if done.returncode != 0:
        text = done.stdout + done.stderr
        reason = text.strip().splitlines()[-1] if text.strip() else f"pip exited with {done.returncode}"
        if _NO_NETWORK.search(text):
            pytest.skip(f"colcon is not installed and cannot be installed without a network: {reason}")
        pytest.fail(f"pip could not install {COLCON_REQUIREMENTS}: {text[-2000:]}")
    return [target]


@pytest.fixture(scope="module")
def ament_install(tmp_path_factory: pytest.TempPathFactory, colcon_pythonpath: list[Path]) -> AmentInstall:
    """``colcon build`` of the source tree (colcon's default, isolated layout)."""
    return colcon_build(tmp_path_factory.mktemp("colcon-ws"), extra_pythonpath=colcon_pythonpath, timeout_s=180)


@pytest.fixture(scope="module")
def sourced(ament_install: AmentInstall) -> dict[str, str]:
    """What ``. install/local_setup.sh`` sets."""
    return sourced_environment(ament_install.install_base)


@pytest.mark.stack
def test_colcon_install_has_everything_ros2_run_needs(ament_install: AmentInstall, sourced: dict[str, str]) -> None:
    prefix = ament_install.prefix
    assert prefix == ament_install.install_base / PACKAGE
    assert check_layout(prefix) == []
    executables = package_executables(prefix)
    assert set(executables) == set(expected_node_executables()) == {exe for exe, _ in NODES}
    for path in executables.values():
        # colcon ran setup.py with this interpreter: the scripts run in this venv (rclpy, pin).
        assert path.read_text().splitlines()[0] == f"#!{sys.executable}"
    installed = prefix / "share" / PACKAGE
    assert (installed / "package.xml").read_bytes() == (source_tree() / "package.xml").read_bytes()
    source_yaml = sorted(p.relative_to(source_tree()) for p in source_tree().glob("config/**/*.yaml"))
    assert sorted(p.relative_to(installed) for p in installed.glob("config/**/*.yaml")) == source_yaml
    # the generated URDF of every parameter set, as committed
    source_urdf = sorted(source_tree().glob("urdf/*.urdf"))
    assert source_urdf and [(installed / "urdf" / p.name).read_text() for p in source_urdf] == [
        p.read_text() for p in source_urdf]
    # Every module of the package was installed (find_packages found every subpackage).
    site = next((prefix / "lib").glob("python3*/site-packages")) / PACKAGE
    source_py = {p.relative_to(source_tree() / PACKAGE) for p in (source_tree() / PACKAGE).rglob("*.py")}
    assert {p.relative_to(site) for p in site.rglob("*.py")} == source_py

    # The sourced environment: the ament index finds the prefix, as ros2 run would.
    assert sourced["AMENT_PREFIX_PATH"].split(os.pathsep)[0] == str(prefix)
    assert sourced["PYTHONPATH"].split(os.pathsep)[0] == str(site.parent)
    env = {**os.environ, **sourced}
    assert package_prefix(PACKAGE, env) == prefix
    lookup = subprocess.run(
        [sys.executable, "-c", "from ament_index_python.packages import get_package_prefix as g; print(g('ur5_smfc'))"],
        env=env, capture_output=True, text=True, timeout=60, check=True,
    )
    assert Path(lookup.stdout.strip().splitlines()[-1]) == prefix
    # With the install sourced the prefix's copy of the package is imported; without it the
    # venv's own install (the scripts would then run the venv's code, not the prefix's).
    assert module_origin(sys.executable, env).is_relative_to(site)
    bare = {k: v for k, v in os.environ.items() if k not in sourced}
    assert not module_origin(sys.executable, bare).is_relative_to(ament_install.install_base)


def _children() -> dict[int, tuple[list[str], dict[str, str]]]:
    """Command line and environment of every live child of this process (from /proc)."""
    out: dict[int, tuple[list[str], dict[str, str]]] = {}
    me = os.getpid()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            if int(stat.rsplit(")", 1)[1].split()[1]) != me:
                continue
            argv = [a.decode() for a in (entry / "cmdline").read_bytes().split(b"\0") if a]
            environ = dict(
                item.decode(errors="replace").partition("=")[::2]
                for item in (entry / "environ").read_bytes().split(b"\0") if item
            )
        except (OSError, ValueError, IndexError):
            continue  # ended meanwhile
        out[int(entry.name)] = (argv, environ)
    return out


@pytest.mark.stack
def test_stack_runs_from_the_prefix_executables(
    ament_install: AmentInstall, sourced: dict[str, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for name, value in sourced.items():  # as if the user had sourced install/local_setup.sh
        monkeypatch.setenv(name, value)
    prefix = package_prefix(PACKAGE, os.environ)
    site = next((prefix / "lib").glob("python3*/site-packages"))
    seen: dict[int, tuple[list[str], dict[str, str]]] = {}

    def watch(sim_s: float, total_s: float, note: str) -> None:
        del sim_s, total_s, note
        for pid, info in _children().items():
            seen.setdefault(pid, info)

    summary = run_and_analyse(experiment_from_dict(SHORT), tmp_path / "run", RunOptions(prefix=prefix), progress=watch)
    assert summary["failure"] is None
    assert summary["exit_codes"] == {exe: 0 for exe, _ in NODES}, summary["exit_codes"]
    assert summary["metrics"]["steps"]["samples"] == summary["steps_planned"] == 301

    nodes = {Path(argv[1]).name: (pid, argv, environ) for pid, (argv, environ) in seen.items() if len(argv) > 1}
    assert set(nodes) == {exe for exe, _ in NODES}, {pid: argv for pid, (argv, _) in seen.items()}
    for exe, (pid, argv, environ) in nodes.items():
        assert argv[0] == sys.executable and argv[1] == str(prefix / "lib" / PACKAGE / exe), argv
        assert argv[2] == "--ros-args"
        assert environ["ROS_DOMAIN_ID"] == str(summary["ros_domain_id"])
        assert environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert environ["PYTHONPATH"].split(os.pathsep)[0] == str(site)
        assert environ["AMENT_PREFIX_PATH"].split(os.pathsep)[0] == str(prefix)
        if "pids" in summary:
            assert summary["pids"][exe] == pid
    # Each node imported its main module from the prefix (the install compiled nothing, so a
    # cached bytecode file there was written by the node that imported it).
    if not sys.flags.dont_write_bytecode and not os.environ.get("PYTHONDONTWRITEBYTECODE"):
        for exe, module in NODE_MODULES.items():
            assert list((site / PACKAGE / "nodes" / "__pycache__").glob(f"{module}.*.pyc")), exe

