"""Figures of the dynamics identification (matplotlib on an Agg canvas, no pyplot).

- :func:`torque_figure`: the real arm's target torque against the model torque over time,
  one panel a joint, for the models compared (``scripts/identify_dynamics.py``);
- :func:`current_figure`: the measured motor current against the fitted current model;
- :func:`residual_figure`: the model torque minus the recorded one over time, per joint (the
  residuals of the identified set, in sample or held out);
- :func:`cross_validation_figure`: held-out RMS per joint, before and after, per fold.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from ur5_smfc.analysis.bag_figures import new_figure
from ur5_smfc.core.robot import JOINT_NAMES, N_JOINTS

__all__ = ["torque_figure", "current_figure", "residual_figure", "cross_validation_figure"]

_MEASURED = {"color": "black", "linewidth": 1.0, "zorder": 3}
_MODEL_COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:purple")


def _check_series(t_s: np.ndarray, measured: np.ndarray, models: Mapping[str, np.ndarray]) -> None:
    t = np.asarray(t_s)
    if t.ndim != 1 or np.shape(measured) != (len(t), N_JOINTS):
        raise ValueError(f"t must be (N,) and the measured signal (N, {N_JOINTS}), got {t.shape}, {np.shape(measured)}")
    for name, m in models.items():
        if np.shape(m) != (len(t), N_JOINTS):
            raise ValueError(f"model {name!r} must be (N, {N_JOINTS}), got {np.shape(m)}")


def _joint_panels(
    title: str,
    t_s: np.ndarray,
    measured: np.ndarray,
    measured_label: str,
    models: Mapping[str, np.ndarray],
    unit: str,
    notes: Sequence[str] = (),
) -> Figure:
    _check_series(t_s, measured, models)
    fig = new_figure(11.0, 13.0)
    axes = fig.subplots(N_JOINTS, 1, sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(t_s, measured[:, j], label=measured_label, **_MEASURED)
        for i, (name, m) in enumerate(models.items()):
            err = float(np.sqrt(np.mean((m[:, j] - measured[:, j]) ** 2)))
            ax.plot(t_s, m[:, j], color=_MODEL_COLOURS[i % len(_MODEL_COLOURS)], linewidth=0.9,
                    label=f"{name} (RMS error {err:.3g} {unit})", zorder=4 + i)
        note = f" — {notes[j]}" if j < len(notes) and notes[j] else ""
        ax.set_ylabel(f"{j + 1}: {JOINT_NAMES[j].replace('_joint', '')}\n[{unit}]")
        ax.set_title(f"joint {j + 1}{note}", fontsize=9, loc="left")
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def torque_figure(
    title: str, t_s: np.ndarray, measured_nm: np.ndarray, models_nm: Mapping[str, np.ndarray]
) -> Figure:
    """The recorded target torque (black) against each model's torque at the targets [N m]."""
    return _joint_panels(title, t_s, measured_nm, "log_m_target (recorded)", models_nm, "N m")


def current_figure(
    title: str, t_s: np.ndarray, measured_a: np.ndarray, model_a: np.ndarray, notes: Sequence[str] = ()
) -> Figure:
    """The recorded motor current (black) against the current model (tau + F) / k [A].

    ``notes``: a remark a joint in its panel title (e.g. whether its friction was kept).
    """
    return _joint_panels(title, t_s, measured_a, "log_i_actual (recorded)", {"(tau + friction) / k": model_a}, "A", notes)


def residual_figure(title: str, t_s: np.ndarray, residuals_nm: Mapping[str, np.ndarray]) -> Figure:
    """Model torque minus ``log_m_target`` over time [N m], one panel a joint, one line a model.

    Args:
        title: the figure's title.
        t_s: sample times (N,) [s].
        residuals_nm: label -> (N, 6) residuals (e.g. "fitted on both", "fitted on the other").

    Raises:
        ValueError: no residuals, or arrays of other shapes.
    """
    if not residuals_nm:
        raise ValueError("residual_figure needs at least one series")
    _check_series(t_s, np.zeros((len(np.asarray(t_s)), N_JOINTS)), residuals_nm)
    fig = new_figure(11.0, 13.0)
    axes = fig.subplots(N_JOINTS, 1, sharex=True)
    for j, ax in enumerate(axes):
        for i, (name, r) in enumerate(residuals_nm.items()):
            r = np.asarray(r, dtype=float)
            err = float(np.sqrt(np.mean(r[:, j] ** 2)))
            ax.plot(t_s, 1e3 * r[:, j], color=_MODEL_COLOURS[i % len(_MODEL_COLOURS)], linewidth=0.7,
                    label=f"{name} (RMS {1e3 * err:.3g} mN m)", zorder=3 + i)
        ax.axhline(0.0, color="black", linewidth=0.5)
        ax.set_ylabel(f"{j + 1}: {JOINT_NAMES[j].replace('_joint', '')}\n[mN m]")
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def cross_validation_figure(folds: Sequence[Mapping[str, object]]) -> Figure:
    """Bars of the held-out RMS per joint [N m], log scale, one group of bars a fold.

    Args:
        folds: per fold, ``held_out`` (name) and ``rms`` (label -> (6,) RMS [N m]).
    """
    if not folds:
        raise ValueError("cross_validation_figure needs at least one fold")
    fig = new_figure(11.0, 3.6 * len(folds))
    axes = np.atleast_1d(fig.subplots(len(folds), 1, squeeze=False)[:, 0])
    x = np.arange(N_JOINTS)
    for ax, fold in zip(axes, folds, strict=True):
        series = dict(fold["rms"])  # type: ignore[arg-type]
        width = 0.8 / max(len(series), 1)
        for i, (label, values) in enumerate(series.items()):
            v = np.asarray(values, dtype=float)
            ax.bar(x + (i - (len(series) - 1) / 2) * width, v, width, label=label,
                   color=_MODEL_COLOURS[i % len(_MODEL_COLOURS)])
        ax.set_yscale("log")
        ax.set_xticks(x, [f"{j + 1}" for j in range(N_JOINTS)])
        ax.set_xlabel("joint")
        ax.set_ylabel("held-out RMS [N m]")
        ax.set_title(f"held out: {fold['held_out']}", fontsize=9, loc="left")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    return fig
