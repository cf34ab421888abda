"""An experiment through the node processes, recorded, then its bag analysed.

The composition of :func:`ur5_smfc.launch.experiment_run.run_experiment` (processes,
recording, timing) and :func:`ur5_smfc.analysis.bag_analysis.metrics_from_bag` (the same
function ``analyze_bag.py`` uses): ``summary.json`` gains the tracking figures (``metrics``,
``E_p``, ``E_o``). A failed run is analysed too, from its recovered bag, before the error is
raised again. The analysis' warnings are kept in ``summary["metrics"]["warnings"]``, not
issued as Python warnings: the caller prints them once (``run_experiment.py`` does).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

from ur5_smfc.analysis.bag_analysis import metrics_from_bag
from ur5_smfc.core.errors import Ur5SmfcError
from ur5_smfc.core.experiment import ExperimentConfig
from ur5_smfc.analysis.bag_analysis import BagAnalysisWarning
from ur5_smfc.launch.experiment_run import (
    DomainCallback,
    ProgressCallback,
    RunError,
    RunOptions,
    StartCallback,
    run_experiment,
)

__all__ = ["run_and_analyse"]


def _add_metrics(out: Path, summary: dict[str, Any], recover: bool) -> str | None:
    """Analyse the run's bag into ``summary`` (and summary.json); the reason it failed, if it did."""
    bag = Path(summary.get("bag", out / "bag"))
    problem = None
    summary["metrics"] = None
    if bag.exists():
        try:
            with warnings.catch_warnings():  # each is in the metrics' "warnings"
                warnings.simplefilter("ignore", BagAnalysisWarning)
                summary["metrics"] = metrics_from_bag(bag, recover=recover)
        except Ur5SmfcError as err:
            problem = f"bag could not be analysed: {err}"
    metrics = summary["metrics"] or {}
    summary["E_p"], summary["E_o"] = metrics.get("E_p"), metrics.get("E_o")
    if problem and not summary.get("failure"):
        summary["failure"] = problem
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return problem


def run_and_analyse(
    config: ExperimentConfig,
    out_dir: str | Path,
    options: RunOptions | None = None,
    progress: ProgressCallback | None = None,
    on_start: StartCallback | None = None,
    on_domain: DomainCallback | None = None,
) -> dict[str, Any]:
    """Run ``config`` through the five node processes (``run_experiment``), then add the
    bag's tracking figures to the summary; return it.

    Raises:
        the errors of ``run_experiment`` (after the failed run's bag is analysed), and
        RunError when the bag of a finished run cannot be analysed.
    """
    out = Path(out_dir)
    try:
        summary = run_experiment(config, out, options, progress, on_start, on_domain)
    except RunError:
        path = out / "summary.json"
        if path.exists():
            _add_metrics(out, json.loads(path.read_text()), recover=True)
        raise
    problem = _add_metrics(out, summary, recover=False)
    if problem:
        raise RunError(problem)
    return summary
