#!/usr/bin/env python3
"""Analyse recorded runs from their rosbag2 MCAP bags alone (no ROS, no rclpy needed).

    analyze_bag.py BAG --out DIR
        DIR/metrics.json   every figure (ur5_smfc.analysis.bag_analysis.metrics_from_bag)
        DIR/report.md      the same as tables, with the figures
        DIR/figures/*.png  joints, cartesian_xyz, orientation, xy_plane (zoomed inset),
                           tracking_error, torques (against the limits)

    analyze_bag.py A B C --out DIR [--labels PD SMC SMFC]
        DIR/<label>/...    the above for each bag
        DIR/report.md, DIR/comparison.json   one row per bag, Table 3 style, with each run's
                           mode, law and real-time timing (late or missing periods,
                           protective stops, command latency)
        DIR/figures/compare_*.png                the runs overlaid (--figures comparison: only these)

The reference streams may be batched: /joint_reference with several points per message
(point i at header.stamp + time_from_start), the desired poses on /cartesian_reference
(PoseStamped) and/or /cartesian_path (nav_msgs/Path, one pose per instant); the figures
are those of the same run sent one instant per message.

A BAG is a bag directory (with metadata.yaml) or a bare .mcap file. Labels come from
--labels, else the bag's metadata (custom_data label / law), else the directory name (the
parent's for a bag called "bag", as run_experiment.py writes DIR/bag).

A damaged bag (recording killed, disk full) is analysed as far as its MCAP chunks are
intact, with a warning; --strict refuses it instead. When a summary.json lies beside the
bag (run_experiment.py's layout), its numbers are compared exactly with the analysis;
--check-summary makes a difference (or no summary) an error.

Exit status: 0 done; 1 a bag cannot be read or analysed (the message names the file and
what is wrong); 2 bad command line; 3 --check-summary found a difference.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, never a display; set before anything imports pyplot

from ur5_smfc.analysis.bag_analysis import (  # noqa: E402
    BagAnalysis,
    BagAnalysisError,
    SummaryComparison,
    TopicNames,
    analyze_bag,
    compare_with_summary,
    comparison_table,
    label_slug,
)
from ur5_smfc.analysis.bag_figures import comparison_figures, run_figures  # noqa: E402
from ur5_smfc.analysis.report import comparison_report, run_report  # noqa: E402
from ur5_smfc.bag.errors import BagReadError  # noqa: E402

PROG = "analyze_bag.py"
EXIT_ERROR = 1
EXIT_SUMMARY_MISMATCH = 3


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    parser = argparse.ArgumentParser(
        prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("bags", nargs="+", type=Path, metavar="BAG", help="bag directory or .mcap file")
    parser.add_argument("--out", required=True, type=Path, help="output directory (created)")
    parser.add_argument("--labels", nargs="+", metavar="LABEL", help="one name per bag for tables and legends")
    parser.add_argument(
        "--strict", action="store_true", help="refuse damaged bags instead of analysing their intact part"
    )
    parser.add_argument(
        "--figures", choices=("all", "comparison", "none"), default="all",
        help="figures to draw: all (default), only the overlaid comparison ones, or none",
    )
    parser.add_argument("--no-figures", dest="figures", action="store_const", const="none",
                        help="same as --figures none")
    parser.add_argument(
        "--check-summary", action="store_true",
        help="require the summary.json beside each bag to agree exactly with the analysis",
    )
    defaults = TopicNames()
    for name in vars(defaults):
        parser.add_argument(
            f"--{name.replace('_', '-')}-topic", dest=f"topic_{name}", default=getattr(defaults, name),
            metavar="TOPIC", help=f"topic of the {name.replace('_', ' ')} stream (default %(default)s)",
        )
    return parser


def _summary_beside(bag: Path) -> Path:
    bag_dir = bag.parent if bag.suffix == ".mcap" else bag
    return bag_dir.resolve().parent / "summary.json"


def _write_json(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")


def _read_summary(bag: Path) -> tuple[Path, dict[str, Any] | None]:
    """The summary.json beside ``bag`` and its content (None when there is none).

    Raises:
        BagAnalysisError: it exists but is not readable JSON.
    """
    summary_file = _summary_beside(bag)
    if not summary_file.is_file():
        return summary_file, None
    try:
        summary = json.loads(summary_file.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise BagAnalysisError(bag, f"{summary_file} is not readable JSON: {err}") from err
    return summary_file, summary if isinstance(summary, dict) else {}


def _analyse(bag: Path, label: str | None, args: argparse.Namespace, topics: TopicNames) -> BagAnalysis:
    """Analyse one bag; print each warning once, unless the run's summary.json holds it
    already (``run_experiment.py`` printed it when the run ended)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            analysis = analyze_bag(bag, recover=not args.strict, topics=topics, label=label)
        finally:
            try:
                summary = _read_summary(bag)[1] or {}
            except BagAnalysisError:
                summary = {}
            said = set((summary.get("metrics") or {}).get("warnings") or [])
            texts = list(dict.fromkeys(str(w.message) for w in caught))  # each once
            for text in texts:
                if text not in said:
                    print(f"{PROG}: warning: {bag}: {text}", file=sys.stderr)
            if any(text in said for text in texts):
                print(f"{PROG}: {bag}: {sum(text in said for text in texts)} warnings as printed when the run "
                      "ended (report.md lists them)", file=sys.stderr)
    return analysis


def _write_run(
    analysis: BagAnalysis, out: Path, args: argparse.Namespace
) -> tuple[SummaryComparison | None, Path, dict[str, Any] | None]:
    out.mkdir(parents=True, exist_ok=True)
    _write_json(out / "metrics.json", analysis.metrics)
    figures = run_figures(analysis, out / "figures") if args.figures == "all" else []
    summary_file, summary = _read_summary(analysis.path)
    check = None if summary is None else compare_with_summary(analysis.metrics, summary)
    report = run_report(
        analysis.metrics, [str(p.relative_to(out)) for p in figures], check, str(summary_file) if check else None,
        summary,
    )
    (out / "report.md").write_text(report)
    return check, summary_file, summary


def _distinct_labels(analyses: Sequence[BagAnalysis]) -> list[BagAnalysis]:
    """The analyses with repeated labels numbered (``smfc``, ``smfc-2``): tables, legends
    and run directories need distinct names."""
    seen: dict[str, int] = {}
    out = []
    for a in analyses:
        seen[a.label] = seen.get(a.label, 0) + 1
        if seen[a.label] > 1:
            label = f"{a.label}-{seen[a.label]}"
            a = replace(a, label=label, metrics={**a.metrics, "label": label})
        out.append(a)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.labels is not None and len(args.labels) != len(args.bags):
        parser.error(f"--labels gives {len(args.labels)} names for {len(args.bags)} bags")
    try:
        topics = TopicNames(**{name: getattr(args, f"topic_{name}") for name in vars(TopicNames())})
    except ValueError as err:
        parser.error(str(err))
    labels: list[str | None] = list(args.labels) if args.labels else [None] * len(args.bags)
    status = 0
    try:
        analyses = [_analyse(bag, label, args, topics) for bag, label in zip(args.bags, labels)]
        analyses = _distinct_labels(analyses)
        single = len(analyses) == 1
        reports: dict[str, str] = {}
        summaries: dict[str, dict[str, Any]] = {}
        for a in analyses:
            run_dir = args.out if single else args.out / label_slug(a.label)
            check, summary_file, summary = _write_run(a, run_dir, args)
            summaries[a.label] = summary or {}
            reports[a.label] = str((run_dir / "report.md").relative_to(args.out))
            m = a.metrics
            e_p, e_o = (f"{v:.4g}" if v is not None else "n/a" for v in (m["E_p"], m["E_o"]))
            line = f"{a.label}: {m['steps']['samples']} samples, E_p = {e_p} m, E_o = {e_o} -> {run_dir}"
            print(line)
            if check is not None:
                verdict = "all equal" if check.agrees else f"{len(check.mismatches)} differ"
                print(f"{a.label}: {summary_file}: {check.compared} numbers compared with the analysis, {verdict}")
                for mismatch in check.mismatches:
                    print(f"  {mismatch}", file=sys.stderr)
            if args.check_summary and (check is None or not check.agrees):
                what = "missing" if check is None else ("shares no figure" if not check.compared else "differs")
                print(f"{PROG}: error: {a.path}: summary {summary_file} {what}", file=sys.stderr)
                status = EXIT_SUMMARY_MISMATCH
        if not single:
            table = comparison_table([a.metrics for a in analyses], [summaries[a.label] for a in analyses])
            _write_json(args.out / "comparison.json", table)
            figures = (
                [] if args.figures == "none" else comparison_figures(analyses, table["rows"], args.out / "figures")
            )
            (args.out / "report.md").write_text(
                comparison_report(table, [str(p.relative_to(args.out)) for p in figures], reports)
            )
            print(f"comparison of {len(analyses)} runs -> {args.out / 'report.md'}")
    except (BagReadError, BagAnalysisError) as err:
        strict_refusal = args.strict and isinstance(err, BagReadError)
        hint = " (run without --strict to analyse the intact part)" if strict_refusal else ""
        print(f"{PROG}: error: {err}{hint}", file=sys.stderr)
        return EXIT_ERROR
    return status


if __name__ == "__main__":
    raise SystemExit(main())
