"""Markdown reports of analysed bags: one run (``report.md``) and a comparison (``comparison.md``).

Both take the JSON-ready dictionaries of :mod:`ur5_smfc.analysis.bag_analysis` (so a report
can be rebuilt from ``metrics.json`` alone) and figure paths relative to the report.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ur5_smfc.analysis.bag_analysis import SummaryComparison

__all__ = ["format_value", "run_report", "comparison_report"]


def format_value(value: Any, scale: float = 1.0, digits: int = 4) -> str:
    """A number for a table: ``digits`` significant digits, ``n/a`` for None."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value) if scale == 1.0 else f"{value * scale:.{digits}g}"
    if isinstance(value, float):
        return f"{value * scale:.{digits}g}"
    return str(value)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def _per_joint(value: Any, j: int, scale: float = 1.0) -> str:
    return "n/a" if value is None else format_value(value[j], scale)


def _section_lines(title: str, section: Mapping[str, Any] | None, missing: str) -> list[str]:
    lines = [f"## {title}", ""]
    if section is None:
        return lines + [missing, ""]
    statuses = ", ".join(f"`{s}`" for s in section.get("statuses", []))
    lines += [f"Last values of the diagnostic statuses {statuses}.", ""]
    rows = [[f"`{k}`", f"`{v}`" if isinstance(v, str) else format_value(v, digits=6)]
            for k, v in section.items() if k != "statuses"]
    return lines + _table(["key", "value"], rows) + [""]


def _completeness_lines(completeness: Mapping[str, Any] | None) -> list[str]:
    """The bag's account per topic (published by the nodes against recorded)."""
    if not completeness or not completeness.get("topics"):
        return ["No node reported what it published: the bag's completeness is unknown.", ""]
    verdict = "complete" if completeness["complete"] else "**incomplete**"
    exact = ("every count is a node's final one" if completeness["exact"] else
             "some node did not report at its end (killed?): its count is a lower bound")
    lines = [f"The bag is {verdict}; {exact}.", ""]
    topics = completeness["topics"]
    lines += _table(
        ["topic", "published", "recorded", "missing", "recorded [%]", "final count", "lost (DDS)"],
        [[f"`{t}`" + (" (best effort)" if a.get("best_effort") else ""), str(a["published"]), str(a["recorded"]),
          str(a["missing"]), format_value(100 * a["fraction"], digits=6), "yes" if a["exact"] else "no",
          str(a["lost_reported"])]
         for t, a in topics.items()],
    )
    if any(a.get("best_effort") for a in topics.values()):
        lines += ["", "A topic the recorder subscribed best effort (the clock QoS) may lose messages on a busy "
                  "machine without making the bag incomplete."]
    return lines + [""]


def run_report(
    metrics: Mapping[str, Any],
    figures: Sequence[str] = (),
    summary_check: SummaryComparison | None = None,
    summary_file: str | None = None,
) -> str:
    """The Markdown report of one analysed bag.

    Args:
        metrics: a :func:`~ur5_smfc.analysis.bag_analysis.metrics_from_bag` dictionary.
        figures: PNG paths relative to the report's directory.
        summary_check: the comparison with the run's summary.json, if there was one.
        summary_file: that summary.json's path, for the text.
    """
    tr = metrics["tracking"]
    steps = metrics["steps"]
    lines = [f"# Run `{metrics['label']}`", "", f"Bag: `{metrics['bag']}`", ""]
    if metrics.get("recovery"):
        rec = metrics["recovery"]
        lines += [
            f"> **Warning: damaged bag.** `{rec['source']}`: {rec['reason']}. Analysed the "
            f"{rec['messages']} messages of the {rec['chunks']} intact chunks (the first "
            f"{rec['intact_bytes']} of {rec['file_bytes']} bytes); everything after the damage is lost.",
            "",
        ]
    if metrics.get("warnings"):
        lines += ["Warnings:", ""] + [f"- {w}" for w in metrics["warnings"]] + [""]
    if summary_check is not None:
        where = f"`{summary_file}`" if summary_file else "summary.json"
        if summary_check.agrees:
            lines += [f"The {summary_check.compared} figures of {where} agree exactly with this analysis.", ""]
        elif summary_check.compared == 0:
            lines += [f"{where} shares no figure with this analysis.", ""]
        else:
            lines += [f"**{len(summary_check.mismatches)} of {summary_check.compared} figures of {where} "
                      "differ from this analysis:**", ""] + [f"- {m}" for m in summary_check.mismatches] + [""]

    dt = steps["dt_s"]
    lines += [
        "## Samples",
        "",
        f"{steps['samples']} common samples (stamps present in every stream used), "
        f"period {format_value(dt, 1e3)} ms, {format_value(steps['duration_s'])} s, "
        f"{steps['missing_steps']} missing steps inside the span.",
        "",
    ]
    lines += _table(
        ["stream", "messages", "repeated stamps", "not in the common samples"],
        [
            [f"`{t}`", str(s["messages"]), str(s["duplicates"]), str(s["dropped"])]
            for t, s in metrics["streams"].items()
        ],
    ) + [""]

    lines += _completeness_lines(metrics.get("completeness"))
    lines += ["## Tracking (eq. 48, 49)", ""]
    if not metrics["cartesian"]["available"]:
        lines += [f"Cartesian figures unavailable: {metrics['cartesian']['reason']}.", ""]
    lines += _table(
        ["figure", "value"],
        [
            ["E_p, mean position error [m]", format_value(metrics["E_p"])],
            ["max position error [m]", format_value(tr["position_error_max_m"])],
            ["E_o, mean orientation error [-]", format_value(metrics["E_o"])],
            ["max orientation error term [-]", format_value(tr["orientation_error_max"])],
            ["mean / max orientation error angle [rad]",
             f"{format_value(tr['rotation_angle_mean_rad'])} / {format_value(tr['rotation_angle_max_rad'])}"],
        ],
    ) + [""]

    tq = metrics.get("torque")
    lines += ["## Per joint", ""]
    names = metrics["joint_names"]
    rows = []
    for j, name in enumerate(names):
        rows.append([
            f"`{name}`",
            _per_joint(tr["joint_error_rms_rad"], j, 1e3),
            _per_joint(tr["joint_error_max_rad"], j, 1e3),
            _per_joint(tr["torque_rms_nm"], j),
            "n/a" if tq is None else format_value(tq["max_abs_nm"][j]),
            "n/a" if tq is None else format_value(tq["limits_nm"][j]),
            "n/a" if tq is None else format_value(100 * tq["peak_fraction_of_limit"][j], digits=3),
            _per_joint(tr["saturation_fraction"], j, 100),
        ])
    lines += _table(
        ["joint", "error RMS [mrad]", "error max [mrad]", "torque RMS [N m]", "max abs torque [N m]",
         "limit [N m]", "peak [% of limit]", "saturated [% of samples]"],
        rows,
    ) + [""]
    if tq is not None:
        lines += [
            f"Torque: {tq['source']}. {tq['clipped_steps']} steps with a command clipped by a limit "
            f"({format_value(tr['saturation_fraction_any'], 100, 3)} % of the samples).",
            "",
        ]
    else:
        lines += ["No torque stream: torque figures unavailable.", ""]

    lines += _section_lines("Inverse kinematics", metrics.get("ik"), "No diagnostics of the `ekf_ik` node in the bag.")
    lines += _section_lines("Timing (hardware)", metrics.get("timing"),
                            "No diagnostics of the `ur5_hardware` node in the bag.")
    lines += _section_lines("Controller", metrics.get("controller"),
                            "No diagnostics of the `smfc_controller` node in the bag.")

    diag = metrics.get("diagnostics") or {}
    if diag:
        lines += ["## All diagnostics", ""]
        rows = []
        for name, status in diag.items():
            for key, v in status["values"].items():
                rows.append([f"`{name}`", f"`{key}`"] + [format_value(v[s], digits=6) for s in ("last", "min", "max")]
                            + [str(v["n"])])
        lines += _table(["status", "key", "last", "min", "max", "samples"], rows) + [""]

    lines += ["## Topics", ""]
    lines += _table(["topic", "type", "messages"],
                    [[f"`{t}`", f"`{i['type']}`", str(i["messages"])] for t, i in metrics["topics"].items()]) + [""]
    if figures:
        lines += ["## Figures", ""]
        for f in figures:
            lines += [f"![{f}]({f})", ""]
    return "\n".join(lines)


def comparison_report(
    table: Mapping[str, Any], figures: Sequence[str] = (), reports: Mapping[str, str] | None = None
) -> str:
    """The Markdown comparison of several runs, in the style of the paper's Table 3.

    Args:
        table: a :func:`~ur5_smfc.analysis.bag_analysis.comparison_table` dictionary.
        figures: overlaid figure PNG paths relative to the report's directory.
        reports: label -> relative path of each run's report.md.
    """
    rows = table["rows"]
    lines = ["# Comparison of runs", "", "Tracking errors (Table 3 style: mean over the samples, eq. 48 and 49):", ""]
    laws = any(r.get("law") for r in rows)
    lines += _table(
        ["Method", "E_p (m)", "E_o (rad)"] + (["law (from /diagnostics)"] if laws else []),
        [[r["label"], format_value(r["E_p_m"]), format_value(r["E_o"])] + ([format_value(r.get("law"))] if laws else [])
         for r in rows],
    ) + [
        "",
        "E_o is the mean of |e_o - (1, 0, 0, 0)| (sign-canonical error quaternion): dimensionless, "
        "about half the error angle, although the paper labels it rad.",
        "",
    ]
    lines += ["Details:", ""]
    lines += _table(
        ["run", "samples", "max position error [m]", "max E_o term [-]", "max error angle [rad]",
         "torque RMS [N m] (norm over joints)", "saturated samples [%]", "clipped steps", "IK failures"],
        [
            [r["label"], str(r["samples"]), format_value(r["position_error_max_m"]),
             format_value(r["orientation_error_max"]), format_value(r["rotation_angle_max_rad"]),
             format_value(r["torque_rms_total_nm"]), format_value(r["saturation_fraction_any"], 100, 3),
             format_value(r["clipped_steps"]), format_value(r["ik_failures"])]
            for r in rows
        ],
    ) + [""]
    names = table["joint_names"]
    lines += ["Torque RMS per joint [N m]:", ""]
    lines += _table(["run"] + [f"`{n}`" for n in names],
                    [[r["label"]] + [_per_joint(r["torque_rms_nm"], j) for j in range(len(names))]
                     for r in rows]) + [""]
    lines += ["Joint error RMS per joint [mrad]:", ""]
    lines += _table(["run"] + [f"`{n}`" for n in names],
                    [[r["label"]] + [_per_joint(r["joint_error_rms_rad"], j, 1e3) for j in range(len(names))]
                     for r in rows]) + [""]
    lines += ["Bags:", ""] + [f"- {r['label']}: `{r['bag']}`" for r in rows] + [""]
    if reports:
        lines += ["Run reports:", ""] + [f"- [{label}]({path})" for label, path in reports.items()] + [""]
    if figures:
        lines += ["## Figures", ""]
        for f in figures:
            lines += [f"![{f}]({f})", ""]
    return "\n".join(lines)
