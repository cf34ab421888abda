"""Markdown reports of analysed bags: one run and a comparison of several (each ``report.md``).

Both take the JSON-ready dictionaries of :mod:`ur5_smfc.analysis.bag_analysis` (so a report
can be rebuilt from ``metrics.json`` alone) and figure paths relative to the report.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ur5_smfc.analysis.bag_analysis import SummaryComparison
from ur5_smfc.analysis.table3 import PAPER_TABLE3

__all__ = ["format_value", "run_identity", "run_report", "comparison_report"]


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


def _number(section: Mapping[str, Any] | None, key: str) -> float | None:
    """A numeric diagnostic value of a node section (None when absent or not a number)."""
    value = (section or {}).get(key)
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _count_text(value: float | None) -> str:
    return "n/a" if value is None else str(int(value))


def _seconds(value_s: float) -> str:
    """A duration: ``9.8 ms``, ``1.2 s``, ``850 us``."""
    if value_s >= 1.0:
        return f"{value_s:.3g} s"
    if value_s >= 1e-3:
        return f"{value_s * 1e3:.3g} ms"
    return f"{value_s * 1e6:.3g} us"


def run_identity(metrics: Mapping[str, Any], summary: Mapping[str, Any] | None = None) -> dict[str, str | None]:
    """The run's ``experiment``, ``law`` and ``mode``: from the summary.json beside the bag
    where there is one, else from the nodes' diagnostics in the bag (the controller's
    ``law``, the hardware's ``mode``); None where neither says."""
    summary = summary or {}
    law = (metrics.get("controller") or {}).get("law") or summary.get("law")
    mode = summary.get("mode") or (metrics.get("timing") or {}).get("mode")
    experiment = summary.get("experiment")
    return {"experiment": str(experiment) if experiment else None, "law": str(law) if law else None,
            "mode": str(mode) if mode else None}


def _title(metrics: Mapping[str, Any], ident: Mapping[str, str | None]) -> str:
    parts = [f"experiment {ident['experiment']}" if ident["experiment"] else None,
             f"law {ident['law']}" if ident["law"] else None, ident["mode"]]
    said = ", ".join(p for p in parts if p)
    return f"# Run `{metrics['label']}`" + (f": {said}" if said else "")


def _paper_lines(metrics: Mapping[str, Any], law: str | None) -> list[str]:
    """E_p and E_o beside the paper's Table 3 row of the run's law."""
    paper = PAPER_TABLE3.get(law or "")
    head = ["figure", "this run", f"paper's Table 3 ({law.upper()}, trajectory 2)" if paper else "paper's Table 3"]
    rows = [["E_p, mean position error [m] (eq. 48)", format_value(metrics["E_p"]),
             format_value(paper["E_p_m"]) if paper else "n/a"],
            ["E_o, mean orientation error [-] (eq. 49)", format_value(metrics["E_o"]),
             format_value(paper["E_o"]) if paper else "n/a"]]
    lines = _table(head, rows)
    if paper and metrics["E_p"] is not None:
        ratio = metrics["E_p"] / paper["E_p_m"]
        lines.append("")
        lines.append(f"E_p is {format_value(ratio, digits=3)} times the paper's"
                     + (" (its PD and SMC rows are the controllers of its reference [39], not this project's laws)."
                        if law in ("pd", "smc") else "."))
    return lines


def _timing_sentence(metrics: Mapping[str, Any], ident: Mapping[str, str | None]) -> list[str]:
    """Late or missing periods, protective stops, the steps without a state, the worst latency."""
    hw = metrics.get("timing")
    if hw is None:
        return ["- No diagnostics of `ur5_hardware` in the bag: late or missing periods and protective stops unknown."]
    steps = _number(hw, "steps")
    late, missing = _number(hw, "late_commands"), _number(hw, "missing_commands")
    overruns, stops = _number(hw, "overrun_periods") or 0.0, _number(hw, "protective_stops")
    share = "" if not steps or late is None or missing is None else f" ({format_value(100 * (late + missing) / steps, digits=2)} %)"
    own = (f"; {int(overruns)} of the missing are the arm's own overrun periods (a tick more than a period late "
           "integrates them after the fact, with no state to answer)") if overruns else ""
    lines = [f"- Late or missing periods: {_count_text(late)} late, {_count_text(missing)} missing of "
             f"{_count_text(steps)} periods{share}{own}.",
             f"- Protective stops: {_count_text(stops)}."]
    samples, planned = metrics["steps"]["samples"], steps
    gap = int(planned - samples) if planned is not None and planned > samples else 0
    unused = max((s.get("dropped", 0) for s in metrics["streams"].values()), default=0)
    if not gap and not unused:
        lines.append("- Steps without a state: none; every stream has a sample at every one of the "
                     f"{samples} stamps.")
    elif overruns and ident.get("mode") == "realtime" and gap <= overruns:
        lines.append(f"- Steps without a state: {gap}, the arm's own overrun periods (no state is published for "
                     "them; the next state shows what they did): not lost data, and left out of E_p and E_o.")
    else:
        lines.append(f"- Steps without a state: {max(gap, unused)} of the planned {_count_text(planned)} have no "
                     "sample of every stream and are left out of E_p and E_o (the appendix's samples table says "
                     "which stream lacks them).")
    worst = _number(hw, "latency_max_us")
    if worst is not None and worst > 1e3 * (metrics["steps"]["dt_s"] or 1e-3):
        p99 = _number(hw, "latency_p99_us")
        wait = ("the hardware waits for every command in lockstep, so a slow one delays the run but is never late"
                if ident.get("mode") == "lockstep" else
                "in real time an answer after the next tick is late (counted above)")
        lines.append(f"- Largest state-to-command time {_seconds(worst * 1e-6)} (`latency_max_us`; p99 "
                     f"{_seconds((p99 or 0.0) * 1e-6)}): a single answer held up, most likely by the machine (a node "
                     f"process waiting for a CPU); {wait}.")
    return lines


def _summary_lines(
    metrics: Mapping[str, Any], ident: Mapping[str, str | None], summary_check: SummaryComparison | None,
    summary_file: str | None,
) -> list[str]:
    """The opening summary (about 15 lines)."""
    steps = metrics["steps"]
    mode = ident.get("mode")
    clock = {"lockstep": "lockstep: the hardware steps time once each command came",
             "realtime": "real time: the arm on the 1 kHz wall clock"}.get(mode or "", "mode not recorded")
    lines = ["## Summary", ""] + _paper_lines(metrics, ident.get("law")) + [""]
    lines += [f"- Mode: {clock}; {steps['samples']} states at {format_value(steps['dt_s'], 1e3)} ms over "
              f"{format_value(steps['duration_s'])} s.",
              f"- Law: {ident.get('law') or 'not recorded'} (the controller's `/diagnostics`)."]
    lines += _timing_sentence(metrics, ident)
    completeness = metrics.get("completeness") or {}
    if completeness.get("topics"):
        lines.append("- Bag: " + ("complete, every published message recorded." if completeness["complete"]
                                  else "**incomplete**: see the appendix."))
    if summary_check is not None:
        where = f"`{summary_file}`" if summary_file else "summary.json"
        if summary_check.agrees:
            lines.append(f"- {where}: its {summary_check.compared} numbers shared with this analysis are equal.")
        elif summary_check.compared:
            lines.append(f"- {where}: **{len(summary_check.mismatches)} of {summary_check.compared} numbers differ** "
                         "from this analysis (listed below).")
    if metrics.get("warnings"):
        lines.append(f"- Warnings of the analysis: {len(metrics['warnings'])}, listed below.")
    return lines + [""]


def _stamp_text(value: Any, origin_ns: int) -> str:
    """A stamp [ns] in seconds from the first state's stamp (-1: none)."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return format_value(value)
    if value < 0:
        return "none"
    return f"{(value - origin_ns) * 1e-9:.3f} s"


def _diagnostic_value(key: str, value: Any, origin_ns: int) -> str:
    """A diagnostic value for a table: stamps in seconds, counts as integers, text quoted."""
    if key.endswith("_ns"):
        return _stamp_text(value, origin_ns)
    if isinstance(value, str):
        return f"`{value}`"
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return format_value(value, digits=6)


def _section_table(title: str, section: Mapping[str, Any] | None, missing: str, origin_ns: int) -> list[str]:
    lines = [f"### {title}", ""]
    if section is None:
        return lines + [missing, ""]
    statuses = ", ".join(f"`{s}`" for s in section.get("statuses", []))
    lines += [f"Last values of the diagnostic statuses {statuses}.", ""]
    rows = [[f"`{k}`", _diagnostic_value(k, v, origin_ns)] for k, v in section.items() if k != "statuses"]
    return lines + _table(["key", "value"], rows) + [""]


def run_report(
    metrics: Mapping[str, Any],
    figures: Sequence[str] = (),
    summary_check: SummaryComparison | None = None,
    summary_file: str | None = None,
    summary: Mapping[str, Any] | None = None,
) -> str:
    """The Markdown report of one analysed bag: a summary of about 15 lines (E_p and E_o
    against the paper's Table 3, mode, law, late or missing periods, protective stops, the
    steps without a state), the tracking figures and the plots, then an appendix with the
    samples and messages per stream, the bag's completeness and the nodes' diagnostics
    (stamps in seconds from the first state, units in the names).

    Args:
        metrics: a :func:`~ur5_smfc.analysis.bag_analysis.metrics_from_bag` dictionary.
        figures: PNG paths relative to the report's directory.
        summary_check: the comparison with the run's summary.json, if there was one.
        summary_file: that summary.json's path, for the text.
        summary: that summary.json's content (the experiment's name and the mode).
    """
    tr = metrics["tracking"]
    steps = metrics["steps"]
    ident = run_identity(metrics, summary)
    origin_ns = int(steps.get("first_stamp_ns") or 0)
    lines = [_title(metrics, ident), "", f"Bag: `{metrics['bag']}`", ""]
    if metrics.get("recovery"):
        rec = metrics["recovery"]
        lines += [
            f"> **Warning: damaged bag.** `{rec['source']}`: {rec['reason']}. Analysed the "
            f"{rec['messages']} messages of the {rec['chunks']} intact chunks (the first "
            f"{rec['intact_bytes']} of {rec['file_bytes']} bytes); everything after the damage is lost.",
            "",
        ]
    lines += _summary_lines(metrics, ident, summary_check, summary_file)
    if metrics.get("warnings"):
        lines += ["Warnings:", ""] + [f"- {w}" for w in metrics["warnings"]] + [""]
    if summary_check is not None and not summary_check.agrees:
        where = f"`{summary_file}`" if summary_file else "summary.json"
        if summary_check.compared == 0:
            lines += [f"{where} shares no number with this analysis.", ""]
        else:
            lines += [f"**{len(summary_check.mismatches)} of the {summary_check.compared} numbers of {where} "
                      "shared with this analysis differ from it:**", ""] + [f"- {m}" for m in summary_check.mismatches] + [""]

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
    ) + ["", "E_o is dimensionless (about half the error angle), although the paper prints rad.", ""]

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
    if figures:
        lines += ["## Figures", ""]
        for f in figures:
            lines += [f"![{f}]({f})", ""]

    lines += ["## Appendix: samples, messages and diagnostics", ""]
    lines += [
        "### Samples", "",
        f"{steps['samples']} common samples (the stamps every stream used has), period "
        f"{format_value(steps['dt_s'], 1e3)} ms, {format_value(steps['duration_s'])} s, "
        f"{steps['missing_steps']} missing steps inside the span. A sample is one instant: a message, "
        "or one point (pose) of a batched message, so a topic of 10-point messages has ten times as "
        "many samples as messages.", "",
    ]
    topics = metrics.get("topics") or {}
    lines += _table(
        ["stream", "samples (instants)", "messages", "repeated stamps", "not in the common samples"],
        [[f"`{t}`", str(s["samples"]), str((topics.get(t) or {}).get("messages", "n/a")), str(s["duplicates"]),
          str(s["dropped"])] for t, s in metrics["streams"].items()],
    ) + [""]
    lines += ["### Bag completeness (messages)", ""] + _completeness_lines(metrics.get("completeness"))
    lines += [f"Stamps (`*_ns`) are given in seconds from the first state's stamp ({origin_ns} ns); "
              "`-1` (none yet) as none. Durations carry their unit in the name (`_us`, `_s`).", ""]
    lines += _section_table("Inverse kinematics", metrics.get("ik"), "No diagnostics of the `ekf_ik` node in the bag.",
                            origin_ns)
    lines += _section_table("Hardware", metrics.get("timing"), "No diagnostics of the `ur5_hardware` node in the bag.",
                            origin_ns)
    lines += _section_table("Controller", metrics.get("controller"),
                            "No diagnostics of the `smfc_controller` node in the bag.", origin_ns)
    diag = metrics.get("diagnostics") or {}
    shown = {name for key in ("ik", "timing", "controller") for name in ((metrics.get(key) or {}).get("statuses") or [])}
    rest = {name: status for name, status in diag.items() if name not in shown}
    if rest:
        lines += ["### Other diagnostics", "", "Every value over the run (samples: the reports that held it).", ""]
        rows = []
        for name, status in rest.items():
            for key, v in status["values"].items():
                rows.append([f"`{name}`", f"`{key}`"] + [_diagnostic_value(key, v[s], origin_ns) for s in ("last", "min", "max")]
                            + [str(v["n"])])
        lines += _table(["status", "key", "last", "min", "max", "samples"], rows) + [""]

    lines += ["### Topics (messages)", ""]
    lines += _table(["topic", "type", "messages"],
                    [[f"`{t}`", f"`{i['type']}`", str(i["messages"])] for t, i in topics.items()]) + [""]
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
    lines = ["# Comparison of runs", "", "Tracking errors (Table 3 style: mean over the samples, eq. 48 and 49), "
             "beside the paper's row of each run's law (trajectory 2; its PD and SMC are the controllers of "
             "its reference [39]):", ""]
    lines += _table(
        ["Method", "mode", "law", "E_p (m)", "E_o (-)", "paper E_p (m)", "paper E_o (-)"],
        [[r["label"], format_value(r.get("mode")), format_value(r.get("law")), format_value(r["E_p_m"]),
          format_value(r["E_o"]), format_value((PAPER_TABLE3.get(r.get("law") or "") or {}).get("E_p_m")),
          format_value((PAPER_TABLE3.get(r.get("law") or "") or {}).get("E_o"))]
         for r in rows],
    ) + [
        "",
        "E_o is the mean of |e_o - (1, 0, 0, 0)| (sign-canonical error quaternion): dimensionless, "
        "about half the error angle, although the paper labels it rad.",
        "",
    ]
    modes = {r.get("mode") for r in rows}
    laws = {r.get("law") for r in rows}
    if len(modes) > 1 or len(laws) > 1:
        differ = " and ".join(w for w, s in (("modes", modes), ("laws", laws)) if len(s) > 1)
        lines += [f"These runs differ in their {differ}: each row says which.", ""]
    lines += ["Timing (the hardware's counts over the run; a missing period had no command before the next "
              "tick, the arm's own overrun periods among them):", ""]
    lines += _table(
        ["run", "mode", "periods", "late", "missing", "of which overrun", "late or missing [%]",
         "protective stops", "latency p50 / p99 / max [us]"],
        [[r["label"], format_value(r.get("mode")), format_value(r.get("steps")), format_value(r.get("late_commands")),
          format_value(r.get("missing_commands")), format_value(r.get("overrun_periods")),
          format_value(r.get("late_or_missing_fraction"), 100, 3), format_value(r.get("protective_stops")),
          " / ".join(format_value(r.get(k), digits=4) for k in ("latency_p50_us", "latency_p99_us", "latency_max_us"))]
         for r in rows],
    ) + [""]
    if "lockstep" in modes:
        lines += ["In lockstep the hardware waits for every command, so none is late or missing and a long "
                  "latency only slows the run.", ""]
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
