"""The opening summary of ``report.md`` (issue 31, item 6): E_p and E_o against the paper's
Table 3, mode, law, late or missing periods, protective stops, the steps without a state and
a large latency explained, in about 15 lines; stamps readable in the appendix."""

from __future__ import annotations

import copy
import re
from pathlib import Path

import pytest

from test_analysis import Run, write_bag
from ur5_smfc.analysis.bag_analysis import metrics_from_bag
from ur5_smfc.analysis.report import run_identity, run_report


@pytest.fixture(scope="module")
def metrics(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The metrics of a synthetic lockstep run of the SMFC (test_analysis's bag)."""
    bag = write_bag(tmp_path_factory.mktemp("summary") / "smfc_run" / "bag", Run(), law="smfc")
    return metrics_from_bag(bag)


def _summary(report: str) -> list[str]:
    return report.split("## Summary", 1)[1].split("\n## ", 1)[0].strip().splitlines()


def test_the_report_opens_with_a_short_summary_against_the_papers_table3(metrics: dict) -> None:
    report = run_report(metrics, summary={"experiment": "default", "mode": "lockstep", "law": "smfc"})
    assert report.startswith("# Run `smfc_run`: experiment default, law smfc, lockstep\n")
    assert report.index("## Summary") < 200 and report.index("## Summary") < report.index("## Appendix")
    summary = _summary(report)
    assert 10 <= len(summary) <= 20, summary
    text = "\n".join(summary)
    assert "| E_p, mean position error [m] (eq. 48) |" in text and "| 8.255e-05 |" in text and "| 0.0002086 |" in text
    assert "- Mode: lockstep" in text and "- Law: smfc" in text and "- Protective stops:" in text
    assert "- Late or missing periods:" in text and "- Steps without a state:" in text
    assert not re.search(r"\d\.\d+e\+0[6-9]", report), "a stamp printed as a float"


def test_real_time_overruns_are_said_to_be_the_arms_own_and_a_long_latency_is_explained(metrics: dict) -> None:
    m = copy.deepcopy(metrics)
    samples = m["steps"]["samples"]
    m["timing"].update(mode="realtime", steps=float(samples + 6), late_commands=0.0, missing_commands=20.0,
                       overrun_periods=6.0, protective_stops=0.0, latency_max_us=70000.0, latency_p99_us=550.0)
    m["controller"]["law"] = "smc"
    assert run_identity(m) == {"experiment": None, "law": "smc", "mode": "realtime"}
    text = "\n".join(_summary(run_report(m)))
    assert "20 missing of " in text and "6 of the missing are the arm's own overrun periods" in text
    assert "- Steps without a state: 6, the arm's own overrun periods" in text and "not lost data" in text
    assert "Largest state-to-command time 70 ms (`latency_max_us`; p99 550 us)" in text
    assert "controllers of its reference [39]" in text  # the paper's SMC is not ours
    assert "| 0.0068 |" in text


def test_the_appendix_counts_samples_and_messages_apart_with_stamps_in_seconds(metrics: dict) -> None:
    report = run_report(metrics)
    appendix = report.split("## Appendix", 1)[1]
    assert "| stream | samples (instants) | messages |" in appendix
    assert "in seconds from the first state's stamp" in appendix
    assert "| `/joint_states` | 500 | 500 |" in appendix
