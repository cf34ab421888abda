#!/usr/bin/env python3
"""A node SIGKILLed mid-run through ``scripts/run_experiment.py``: how long the run takes to end.

For each mode and run, the script starts ``scripts/run_experiment.py`` as a user would (its
own process, its own ROS domain picked by ``run_experiment``, loopback discovery), waits
for the progress display's first line (time has started), sleeps a delay drawn from a fixed
seed, SIGKILLs the victim node (default ``smfc_controller``) by the PID found among the
script's children in /proc, and then polls every child and the script every 5 ms. Printed
per run: kill to script exit [s], kill to each node's exit [s], the script's exit status,
whether the dead node's message is on stderr, whether the bag is closed (the strict reader
opens it) and complete up to the kill (states on the period grid, gapless from step 0 in
lockstep; every command answering a recorded state; the summary's ``bag_completeness``). A figure for docs/faults.md, not a
verdict: the machine's speed is not judged here. JSON of every run under ``--out``.

    python scripts/fault_dead_node.py --out out/faults/dead_node --runs 10
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fault_common import ROOT, write_json

from ur5_smfc.bag.errors import BagReadError
from ur5_smfc.bag.reader import BagReader
from ur5_smfc.launch.process import node_children, pid_alive

__all__ = ["children_of", "kill_one_run", "main"]

SCRIPT = ROOT / "scripts" / "run_experiment.py"
NODE_NAMES = ("bag_recorder", "ur5_hardware", "smfc_controller", "ekf_ik", "trajectory_publisher")
STEP_NS = 1_000_000
POLL_S = 0.005
DEADLINE_S = 300.0  # longest wait for one run's start, and for its end after the kill


def children_of(pid: int) -> dict[str, int]:
    """The node processes started by ``pid``: {executable name: pid}."""
    return node_children(pid, NODE_NAMES)




def _bag_check(bag: Path) -> dict[str, Any]:
    """Whether the bag is closed (the strict reader opens it), its states strictly on the
    t0 + k dt grid (lockstep: t0 = 0 and no step missing; real time: a late tick of the
    hardware skips the periods it integrates, docs/faults.md) and every command answers a
    recorded state."""
    out: dict[str, Any] = {"metadata_yaml": (bag / "metadata.yaml").is_file()}
    try:
        with BagReader(bag) as reader:
            states = np.asarray(reader.joint_states("/joint_states").stamp_ns)
            commands = np.asarray(reader.joint_states("/effort_command").stamp_ns)
    except BagReadError as err:
        out["strict_open"] = f"refused: {err}"
        return out
    out["strict_open"] = "ok"
    out["states"], out["commands"] = int(len(states)), int(len(commands))
    out["states_on_grid"] = bool(len(states) and np.all(np.diff(states) > 0)
                                 and np.all((states - states[0]) % STEP_NS == 0))
    out["states_gapless_from_0"] = bool(np.array_equal(states, np.arange(len(states)) * STEP_NS))
    out["commands_answer_states"] = bool(len(commands) and np.isin(commands, states).all())
    return out


def _bag_ok(mode: str, bag: dict[str, Any]) -> bool:
    """The bag closed and complete up to the kill (see :func:`_bag_check`)."""
    return bool(bag.get("strict_open") == "ok" and bag.get("states_on_grid") and bag.get("commands_answer_states")
                and (mode != "lockstep" or bag.get("states_gapless_from_0")))


def kill_one_run(config_file: Path, out: Path, mode: str, victim: str, delay_s: float) -> dict[str, Any]:
    """One run of ``scripts/run_experiment.py`` with ``victim`` SIGKILLed ``delay_s`` [s] after
    time started; the figures of the module doc."""
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    lines: queue.Queue[str] = queue.Queue()
    command = [sys.executable, str(SCRIPT), "--config", str(config_file), "--out", str(out), "--mode", mode]
    script = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True, env=env)
    assert script.stderr is not None
    stream = script.stderr
    reader = threading.Thread(target=lambda: [lines.put(line) for line in stream], daemon=True)
    reader.start()
    stderr: list[str] = []
    result: dict[str, Any] = {"mode": mode, "victim": victim, "delay_s": delay_s}
    try:
        deadline = time.monotonic() + DEADLINE_S
        while not any(" [" in line and "%" in line for line in stderr):
            if script.poll() is not None or time.monotonic() > deadline:
                result["error"] = "the run never got going"
                return result
            try:
                stderr.append(lines.get(timeout=0.05))
            except queue.Empty:
                pass
        children = children_of(script.pid)
        time.sleep(delay_s)
        if script.poll() is not None or not pid_alive(children.get(victim, -1)):
            result["error"] = "the run ended before the kill"
            return result
        os.kill(children[victim], signal.SIGKILL)
        killed = time.monotonic()
        gone: dict[str, float] = {}
        while script.poll() is None and time.monotonic() - killed < DEADLINE_S:
            now = time.monotonic()
            for name, pid in children.items():
                if name not in gone and not pid_alive(pid):
                    gone[name] = now - killed
            time.sleep(POLL_S)
        exit_s = time.monotonic() - killed
        for name, pid in children.items():
            if name not in gone and not pid_alive(pid):
                gone[name] = exit_s
    finally:
        if script.poll() is None:
            script.kill()
        script.wait()
        for pid in children_of(script.pid).values():  # none should be left: ended by PID if so
            os.kill(pid, signal.SIGKILL)
    reader.join(timeout=10)
    while not lines.empty():
        stderr.append(lines.get())
    text = "".join(stderr)
    summary_path = out / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    completeness = summary.get("bag_completeness") or {}
    result.update(
        exit_status=script.returncode,
        kill_to_exit_s=exit_s,
        kill_to_node_exit_s=gone,
        left_running=[n for n, p in children.items() if pid_alive(p)],
        message_on_stderr=f"node {victim} (pid {children[victim]}) died with exit status -9 (killed by SIGKILL)"
        in text,
        failed_node=(summary.get("failed_node") or {}).get("node"),
        bag=_bag_check(out / "bag"),
        bag_complete=completeness.get("complete"),
    )
    return result


def _config_file(base: Path, duration_s: float | None, out: Path) -> Path:
    """``base``, or a copy of it whose trajectory lasts ``duration_s`` [s]."""
    if duration_s is None:
        return base
    raw = yaml.safe_load(base.read_text())
    raw.setdefault("trajectory", {})["duration_s"] = float(duration_s)
    path = out / f"{base.stem}_{duration_s:g}s.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run the kills, print the table; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="directory of the runs and results.json")
    parser.add_argument("--config", type=Path, default=ROOT / "config" / "experiments" / "realtime.yaml")
    parser.add_argument("--duration_s", type=float, default=None, help="the trajectory's duration [s] (default: the file's)")
    parser.add_argument("--modes", default="realtime,lockstep", help="comma-separated: realtime, lockstep")
    parser.add_argument("--runs", type=int, default=10, help="kills per mode")
    parser.add_argument("--victim", default="smfc_controller", choices=NODE_NAMES[1:])
    parser.add_argument("--seed", type=int, default=29, help="seed of the kill delays")
    parser.add_argument("--table_only", action="store_true",
                        help="run nothing: print the table of --out's results.json, the bags checked again")
    parser.add_argument("--delay_s_realtime", default="0.3,1.5",
                        help="real time: earliest,latest kill after time started [s]")
    parser.add_argument("--delay_s_lockstep", default="0.1,0.5",
                        help="lockstep (2 to 3 x real time here): earliest,latest kill after time started [s]")
    args = parser.parse_args(argv)
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if bad := [m for m in modes if m not in ("realtime", "lockstep")]:
        parser.error(f"--modes: unknown {bad}")
    if args.table_only:
        results = json.loads((args.out / "results.json").read_text())
        for i, run in enumerate(results):
            if "error" not in run:
                run["bag"] = _bag_check(args.out / f"{run['mode']}_{i % args.runs:02d}" / "bag")
        _table(modes, results)
        return 0
    config_file = _config_file(args.config, args.duration_s, args.out)
    rng = random.Random(args.seed)
    delays = {}
    for mode, text in (("realtime", args.delay_s_realtime), ("lockstep", args.delay_s_lockstep)):
        try:
            low, high = (float(x) for x in text.split(","))
        except ValueError:
            parser.error(f"--delay_s_{mode}: expected 'earliest,latest' in seconds, got {text!r}")
        if not 0 <= low <= high:
            parser.error(f"--delay_s_{mode}: expected 0 <= earliest <= latest, got {text!r}")
        delays[mode] = (low, high)
    results: list[dict[str, Any]] = []
    for mode in modes:
        for i in range(args.runs):
            delay = rng.uniform(*delays[mode])
            run = kill_one_run(config_file, args.out / f"{mode}_{i:02d}", mode, args.victim, delay)
            results.append(run)
            write_json(args.out / "results.json", results)
            if "error" in run:
                print(f"{mode} {i:2d}: {run['error']}", flush=True)
                continue
            nodes = ", ".join(f"{n} {t:.2f}" for n, t in sorted(run["kill_to_node_exit_s"].items(), key=lambda x: x[1]))
            bag = run["bag"]
            print(f"{mode} {i:2d}: kill at +{delay:.2f} s; exit {run['exit_status']} after {run['kill_to_exit_s']:.2f} s "
                  f"(nodes gone: {nodes}); message {run['message_on_stderr']}; bag {bag.get('strict_open')}, "
                  f"{bag.get('states')} states on the grid {bag.get('states_on_grid')} (gapless from 0 "
                  f"{bag.get('states_gapless_from_0')}), {bag.get('commands')} commands answering them "
                  f"{bag.get('commands_answer_states')}; bag_completeness complete {run['bag_complete']}", flush=True)
    _table(modes, results)
    return 0


def _table(modes: list[str], results: list[dict[str, Any]]) -> None:
    """Print the figures of every mode's runs."""
    print()
    for mode in modes:
        done = [r for r in results if r["mode"] == mode and "error" not in r]
        if not done:
            continue
        times = np.array([r["kill_to_exit_s"] for r in done])
        ok = sum(r["exit_status"] == 1 and r["message_on_stderr"] and _bag_ok(mode, r["bag"]) and r["bag_complete"]
                 and not r["left_running"] for r in done)
        print(f"{mode}: {len(done)} kills; kill to exit min {times.min():.2f} s, median {np.median(times):.2f} s, "
              f"max {times.max():.2f} s; within 2 s: {int(np.sum(times <= 2.0))} of {len(done)}; exit 1 with the "
              f"message, the bag closed and complete up to the kill, nothing left running: {ok} of {len(done)}")


if __name__ == "__main__":
    sys.exit(main())
