#!/usr/bin/env python3
"""Write the one ROS 2 parameter file of every node for an experiment (``--params-file``).

The file holds the shared settings under ``/**`` and a section per node, exactly as
run_experiment.py writes it for its own runs, but set up for nodes started by hand with
``ros2 run`` (or the installed executables): the hardware starts by itself once a
controller is connected, and the recorder names its bag itself. ``config/ur5_smfc.yaml``
is this script's output for the default experiment:

    scripts/node_params.py --config config/experiments/default.yaml --out config/ur5_smfc.yaml
    ros2 run ur5_smfc ur5_hardware --ros-args --params-file config/ur5_smfc.yaml
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from ur5_smfc.core.errors import ConfigurationError, UnreachablePoseError
from ur5_smfc.core.experiment import build_experiment
from ur5_smfc.core.simulation import initial_joint_positions
from ur5_smfc.experiment_file import load_experiment
from ur5_smfc.launch.experiment_run import RunOptions, node_parameters


def main(argv: list[str] | None = None) -> int:
    """Write the parameter file; exit 2 on a bad experiment."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, required=True, help="experiment file")
    parser.add_argument("--out", type=Path, required=True, help="parameter file to write")
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    args = parser.parse_args(argv)
    try:
        config = load_experiment(args.config)
        q0 = initial_joint_positions(build_experiment(config))
    except (ConfigurationError, UnreachablePoseError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    params = node_parameters(config, q0, RunOptions(mode=args.mode), Path(""))
    params["ur5_hardware"]["autostart"] = True
    params["bag_recorder"]["bag_path"] = ""
    header = (
        f"# Parameters of every ur5_smfc node for the experiment {config.name!r} ({args.mode}).\n"
        f"# Written by scripts/node_params.py --config {args.config} --mode {args.mode}; use with\n"
        "#   ros2 run ur5_smfc <node> --ros-args --params-file <this file>\n"
    )
    doc = {node: {"ros__parameters": p} for node, p in params.items()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
