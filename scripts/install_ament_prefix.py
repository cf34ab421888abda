#!/usr/bin/env python3
"""Install ur5_smfc in the ament layout with ``colcon build`` and check it for ``ros2 run``.

Builds the source tree into ``DIR/install`` (``DIR/build``, ``DIR/log``, ``DIR/colcon.log``)
with this venv's interpreter (colcon-core and colcon-ros come with ``pip install -e .[test]``),
checks the layout ``ros2 run ur5_smfc <node>`` needs (ament index marker, package.xml,
config YAMLs, the five executables in ``lib/ur5_smfc``) and prints the prefix, what sourcing
the install sets, and how to run the stack from it:

    . DIR/install/local_setup.sh
    scripts/run_experiment.py --config FILE --out OUT --prefix PREFIX

Exit status: 0 when the layout is complete, 1 when the build failed or the layout lacks
something (listed), 2 when colcon is not installed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from ur5_smfc.launch.ament_install import (
    COLCON_REQUIREMENTS,
    AmentInstallError,
    check_layout,
    colcon_available,
    colcon_build,
    module_origin,
    package_executables,
    package_prefix,
    sourced_environment,
)


def main(argv: list[str] | None = None) -> int:
    """Build, check and report; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="work directory (build/, install/, log/)")
    parser.add_argument("--merge-install", action="store_true", help="one merged prefix (colcon --merge-install)")
    parser.add_argument("--timeout", type=float, default=300.0, help="deadline of the build [s]")
    args = parser.parse_args(argv)
    if not colcon_available():
        print(
            f"error: colcon is not installed in {sys.prefix}: pip install -e '.[test]' "
            f"(or {' '.join(repr(r) for r in COLCON_REQUIREMENTS)})",
            file=sys.stderr,
        )
        return 2
    try:
        install = colcon_build(args.out, merge_install=args.merge_install, timeout_s=args.timeout)
        changes = sourced_environment(install.install_base)
        env = {**os.environ, **changes}
        prefix = package_prefix("ur5_smfc", env)
        origin = module_origin(sys.executable, env)
    except AmentInstallError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    problems = check_layout(prefix)
    report = {
        "prefix": str(prefix),
        "install_base": str(install.install_base),
        "build_wall_time_s": round(install.wall_time_s, 2),
        "executables": {name: str(path) for name, path in package_executables(prefix).items()},
        "sourced_environment": changes,
        "ur5_smfc_imported_from": str(origin),
        "problems": problems,
    }
    print(json.dumps(report, indent=2))
    if problems:
        print(f"error: the install lacks {len(problems)} item(s) (see 'problems')", file=sys.stderr)
        return 1
    print(f"\n. {install.install_base / 'local_setup.sh'}")
    print(f"scripts/run_experiment.py --config FILE --out OUT --prefix {prefix}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
