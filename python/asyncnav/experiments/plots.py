"""The experiments' figures (matplotlib, drawn off-screen): Fig. 4's sweeps as success against
the swept variable, one line per model with its 95 % interval shaded, and the mean speed
flown below; Table I as success bars at 100 Hz and 10 Hz per model, with intervals."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from asyncnav.experiments.conditions import Experiment, oracle_marked
from asyncnav.files import write_atomically

_X_LABELS = {"speed": "desired speed (m/s)", "density": "obstacle density (1/m$^2$)"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def sweep_figure(experiment: Experiment, rows: Sequence[dict], path: Path) -> Path:
    """Success (with its interval) and mean speed against ``experiment.x``, a line per model;
    dashed for an oracle. Writes a PNG at ``path``."""
    plt = _pyplot()
    fig, (top, bottom) = plt.subplots(
        2, 1, figsize=(7, 6.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]}
    )
    models = list(dict.fromkeys(r["model"] for r in rows))
    for k, model in enumerate(models):
        mine = sorted((r for r in rows if r["model"] == model), key=lambda r: r[experiment.x])
        x = np.array([r[experiment.x] for r in mine])
        style = "--" if mine[0]["oracle"] else "-"
        color = f"C{k}"
        label = oracle_marked(model, mine[0]["oracle"])
        top.plot(x, [100 * r["success"] for r in mine], style, marker="o", color=color, label=label)
        top.fill_between(
            x,
            [100 * r["success_low"] for r in mine],
            [100 * r["success_high"] for r in mine],
            color=color,
            alpha=0.18,
            linewidth=0,
        )
        bottom.plot(x, [r["mean_speed"] for r in mine], style, marker=".", color=color)
    if experiment.x == "speed" and rows:
        lo, hi = min(r["speed"] for r in rows), max(r["speed"] for r in rows)
        bottom.plot([lo, hi], [lo, hi], ":", color="0.4", label="flown = desired")
        bottom.legend(loc="upper left", fontsize=8)
    top.set_ylabel("success rate (%)")
    top.set_ylim(0, 100)
    top.grid(alpha=0.3)
    top.legend(loc="lower left", fontsize=8)
    trials = rows[0]["trials"] if rows else 0
    seed = rows[0]["seed"] if rows else ""
    top.set_title(f"{experiment.title}\n{trials} worlds per point (seed {seed}); 95 % intervals")
    bottom.set_ylabel("mean speed (m/s)")
    bottom.set_xlabel(_X_LABELS[experiment.x])
    bottom.grid(alpha=0.3)
    fig.tight_layout()
    write_atomically(path, lambda f: fig.savefig(f, format="png", dpi=120))
    plt.close(fig)
    return path


def table_figure(experiment: Experiment, loss_rows: Sequence[dict], path: Path) -> Path:
    """Table I as grouped bars: success at 100 Hz and at 10 Hz per model, with intervals and
    the performance loss written above. Writes a PNG at ``path``."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(max(6, 1.9 * len(loss_rows) + 2), 4.5))
    x = np.arange(len(loss_rows))
    width = 0.38
    for offset, key, label in (
        (-0.5, "high", "100 Hz perception"),
        (0.5, "low", "10 Hz perception"),
    ):
        values = np.array([100 * r[f"success_{key}"] for r in loss_rows])
        ci = np.array([r[f"success_{key}_ci"] for r in loss_rows]).reshape(-1, 2) * 100
        err = np.stack([values - ci[:, 0], ci[:, 1] - values]) if len(ci) else None
        ax.bar(x + offset * width, values, width, yerr=err, capsize=3, label=label)
    for k, r in enumerate(loss_rows):
        top = 100 * max(r["success_high_ci"][1], r["success_low_ci"][1])
        ax.text(k, min(top + 2, 103), f"loss {r['loss_points']:.1f} pts", ha="center", fontsize=8)
    names = [oracle_marked(r["model"], r["oracle"]) for r in loss_rows]
    ax.set_xticks(x, [n.replace(" (", "\n(", 1) for n in names], fontsize=8)
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 108)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(experiment.title, fontsize=10)
    fig.tight_layout()
    write_atomically(path, lambda f: fig.savefig(f, format="png", dpi=120))
    plt.close(fig)
    return path
