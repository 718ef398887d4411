"""An experiment's cells as tables: rows with intervals, Table I's performance loss, tests
between models at each condition, and the files they are written to (CSV, JSON, markdown)."""

from __future__ import annotations

import csv
import io
import itertools
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from asyncnav.experiments.cells import results_of, write_json
from asyncnav.experiments.conditions import Experiment, oracle_marked
from asyncnav.experiments.stats import (
    CONFIDENCE,
    holm_adjusted,
    mcnemar_test,
    mean_interval,
    two_proportion_test,
    wilson_interval,
)
from asyncnav.files import write_text_atomically
from asyncnav.spec import Outcome

#: The columns of results.csv, in order.
COLUMNS = (
    "model",
    "oracle",
    "source",
    "density",
    "speed",
    "perception_hz",
    "timing",
    "trials",
    "success",
    "success_low",
    "success_high",
    "collision",
    "collision_low",
    "collision_high",
    "limit",
    "limit_low",
    "limit_high",
    "timeout",
    "timeout_low",
    "timeout_high",
    "mean_speed",
    "mean_speed_low",
    "mean_speed_high",
    "success_speed",
    "mean_aoi",
    "seed",
    "lidar",
    "policy_sha256",
    "asyncnav_version",
    "code_sha256",
    "wall_s",
    "env_steps",
)
_OUTCOMES = (
    ("success", Outcome.GOAL),
    ("collision", Outcome.COLLISION),
    ("limit", Outcome.LIMIT),
    ("timeout", Outcome.TIMEOUT),
)


def row(record: dict) -> dict:
    """One results.csv row of a cell's record: rates with their Wilson intervals, the mean
    speed (m/s) with its t interval, the successful trials' mean speed (m/s; nan when none),
    the mean AoI (s) and the provenance."""
    p = record["provenance"]
    r = results_of(record)
    out = {
        "model": p["model"]["label"],
        "oracle": p["model"]["oracle"],
        "source": p["model"]["source"],
        "density": p["condition"]["density"],
        "speed": p["condition"]["speed"],
        "perception_hz": p["perception_hz"],
        "timing": p["timing"],
        "trials": r.trials,
    }
    for name, outcome in _OUTCOMES:
        k = r.count(outcome)
        low, high = wilson_interval(k, r.trials)
        out |= {name: k / r.trials, f"{name}_low": low, f"{name}_high": high}
    low, high = mean_interval(r.mean_speed)
    out |= {
        "mean_speed": float(np.mean(r.mean_speed)),
        "mean_speed_low": low,
        "mean_speed_high": high,
        "success_speed": r.success_speed,
        "mean_aoi": float(np.mean(r.mean_aoi)),
        "seed": p["seed"],
        "lidar": p["lidar"],
        "policy_sha256": p["policy_sha256"] or "",
        "asyncnav_version": p["asyncnav_version"],
        "code_sha256": p.get("code_sha256", ""),  # cells flown before it was recorded: ""
        "wall_s": record["wall_s"],
        "env_steps": record["env_steps"],
    }
    return out


def significance(records: Sequence[dict], x: str | None) -> list[dict]:
    """At each condition (the x value of a sweep, or the perception rate of Table I), every
    pair of models compared: difference in success (a - b), the two-proportion z-test and
    McNemar's exact test on the paired trials (both models flew the same worlds). ``p`` is
    the test that applies (McNemar's where the trials pair, else the z-test's), ``p_holm`` it
    adjusted by Holm over every test of the experiment, and ``significant`` says p_holm is
    below 1 - CONFIDENCE: an experiment makes tens of comparisons, and at 0.05 each a few
    would come out "significant" by chance alone."""
    groups: dict[object, list[dict]] = {}
    for rec in records:
        p = rec["provenance"]
        key = p["condition"][x] if x else p["condition"]["rate_hz"]
        groups.setdefault(key, []).append(rec)
    tests = []
    for key, group in groups.items():
        for a, b in itertools.combinations(group, 2):
            ra, rb = results_of(a), results_of(b)
            sa, sb = ra.outcome == Outcome.GOAL, rb.outcome == Outcome.GOAL
            z, p_z = two_proportion_test(int(sa.sum()), ra.trials, int(sb.sum()), rb.trials)
            paired = np.array_equal(ra.trial, rb.trial)
            only_a, only_b, p_m = mcnemar_test(sa, sb) if paired else (0, 0, float("nan"))
            tests.append(
                {
                    x or "perception_hz": key,
                    "model_a": a["provenance"]["model"]["label"],
                    "model_b": b["provenance"]["model"]["label"],
                    "success_a": float(sa.mean()),
                    "success_b": float(sb.mean()),
                    "difference": float(sa.mean() - sb.mean()),
                    "z": z,
                    "p_two_proportion": p_z,
                    "only_a": only_a,
                    "only_b": only_b,
                    "p_mcnemar": p_m,
                    "p": p_m if paired else p_z,
                }
            )
    for test, adjusted in zip(tests, holm_adjusted([t["p"] for t in tests]), strict=True):
        test["p_holm"] = adjusted
        test["significant"] = bool(adjusted < 1 - CONFIDENCE)
    return tests


def rate_tests(records: Sequence[dict]) -> dict[str, dict]:
    """Per model of Table I, its highest against its lowest perception rate on the same
    worlds: {label: {"only_high", "only_low", "p_mcnemar"}} (McNemar's exact test on the
    trials one rate succeeded in and the other did not), for the models whose two cells flew
    the same trials."""
    by_model: dict[str, dict[float, dict]] = {}
    for rec in records:
        p = rec["provenance"]
        by_model.setdefault(p["model"]["label"], {})[float(p["perception_hz"])] = rec
    tests = {}
    for label, cells in by_model.items():
        if len(cells) < 2:
            continue
        high, low = results_of(cells[max(cells)]), results_of(cells[min(cells)])
        if not np.array_equal(high.trial, low.trial):
            continue
        only_high, only_low, p = mcnemar_test(
            high.outcome == Outcome.GOAL, low.outcome == Outcome.GOAL
        )
        tests[label] = {"only_high": only_high, "only_low": only_low, "p_mcnemar": p}
    return tests


def performance_loss(rows: Sequence[dict], records: Sequence[dict] = ()) -> list[dict]:
    """Table I's rows: per model, success, mean speed and the successes' mean speed (nan where
    a row has none) at 100 Hz and at 10 Hz perception, and the performance loss (100 Hz
    success - 10 Hz success, percentage points) with McNemar's p of the two rates on the same
    worlds (:func:`rate_tests` of the cells' ``records``; nan without them)."""
    paired = rate_tests(records)
    by_model: dict[str, dict[float, dict]] = {}
    for r in rows:
        by_model.setdefault(r["model"], {})[float(r["perception_hz"])] = r
    table = []
    for model, cells in by_model.items():
        high, low = cells.get(max(cells)), cells.get(min(cells))
        if high is None or low is None or high is low:
            continue
        table.append(
            {
                "model": model,
                "oracle": high["oracle"],
                "success_high": high["success"],
                "success_high_ci": (high["success_low"], high["success_high"]),
                "success_low": low["success"],
                "success_low_ci": (low["success_low"], low["success_high"]),
                "loss_points": 100 * (high["success"] - low["success"]),
                "loss_p_mcnemar": paired.get(model, {}).get("p_mcnemar", math.nan),
                "speed_high": high["mean_speed"],
                "speed_low": low["mean_speed"],
                "success_speed_high": high.get("success_speed", math.nan),
                "success_speed_low": low.get("success_speed", math.nan),
                "trials": low["trials"],
            }
        )
    return table


def _pct(v: float) -> str:
    return f"{100 * v:.1f} %"


def _speed(v: float) -> str:
    return "-" if math.isnan(v) else f"{v:.2f}"


def _p(p: float) -> str:
    return "" if math.isnan(p) else f" (p = {p:.2g})"


def _ci(low: float, high: float) -> str:
    return f"[{100 * low:.1f}, {100 * high:.1f}]"


def markdown(
    experiment: Experiment, rows: Sequence[dict], notes: Sequence[str], records: Sequence[dict] = ()
) -> str:
    """The experiment's table in markdown, ready for the docs: Table I in the paper's
    layout (with the paired test of each model's loss where the cells' ``records`` are
    given), a sweep as one row per model and x value."""
    lines = [f"### {experiment.title}", ""]
    if rows:
        r0 = rows[0]
        lines.append(
            f"{r0['trials']} worlds per cell (seed {r0['seed']}), {r0['lidar']} LiDAR, "
            f"asyncnav {r0['asyncnav_version']}; brackets: {CONFIDENCE:.0%} Wilson intervals."
        )
        lines.append("")
    if experiment.x is None:
        lines += [
            "| model | success 100 Hz | success 10 Hz | performance loss (McNemar p) "
            "| speed 100 Hz m/s | speed 10 Hz m/s | successes' speed 100 / 10 Hz m/s |",
            "|---|---|---|---|---|---|---|",
        ]
        for t in performance_loss(rows, records):
            name = oracle_marked(t["model"], t["oracle"], "*(oracle)*")
            lines.append(
                f"| {name} | {_pct(t['success_high'])} {_ci(*t['success_high_ci'])} "
                f"| {_pct(t['success_low'])} {_ci(*t['success_low_ci'])} "
                f"| {t['loss_points']:.1f} pts{_p(t['loss_p_mcnemar'])} "
                f"| {t['speed_high']:.2f} | {t['speed_low']:.2f} "
                f"| {_speed(t['success_speed_high'])} / {_speed(t['success_speed_low'])} |"
            )
    else:
        unit = "m/s" if experiment.x == "speed" else "/m^2"
        lines += [
            f"| model | {experiment.x} {unit} | perception | success | collision | limit "
            "| timeout | mean speed m/s | successes' speed m/s | mean AoI ms |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in sorted(rows, key=lambda r: (r["model"], r[experiment.x])):
            name = oracle_marked(r["model"], r["oracle"], "*(oracle)*")
            lines.append(
                f"| {name} | {r[experiment.x]:g} | {r['perception_hz']:g} Hz {r['timing']} "
                f"| {_pct(r['success'])} {_ci(r['success_low'], r['success_high'])} "
                f"| {_pct(r['collision'])} | {_pct(r['limit'])} | {_pct(r['timeout'])} "
                f"| {r['mean_speed']:.2f} | {_speed(r['success_speed'])} "
                f"| {1000 * r['mean_aoi']:.0f} |"
            )
    if notes:
        lines.append("")
    lines += [f"- {note}" for note in notes]
    return "\n".join(lines) + "\n"


def write_csv(path: Path, rows: Sequence[dict], columns: Sequence[str]) -> None:
    """``rows`` as CSV at ``path``, written whole."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns), extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomically(path, buffer.getvalue())


def write_report(
    out: Path, experiment: Experiment, records: Sequence[dict], notes: Sequence[str]
) -> dict[str, Path]:
    """Write ``out``/<experiment>/results.csv, results.json, significance.csv and table.md;
    returns their paths by kind."""
    folder = out / experiment.name
    rows = [row(r) for r in records]
    tests = significance(records, experiment.x)
    paths = {
        "csv": folder / "results.csv",
        "json": folder / "results.json",
        "significance": folder / "significance.csv",
        "markdown": folder / "table.md",
    }
    write_csv(paths["csv"], rows, COLUMNS)
    document = {"experiment": experiment.name, "title": experiment.title, "rows": rows}
    document |= {"significance": tests, "notes": list(notes)}
    if experiment.x is None:
        document["performance_loss"] = performance_loss(rows, records)
    write_json(paths["json"], document)
    if tests:
        write_csv(paths["significance"], tests, list(tests[0]))
    else:
        # One model: no tests, and none of an earlier run may stand beside these results.
        paths.pop("significance").unlink(missing_ok=True)
    write_text_atomically(paths["markdown"], markdown(experiment, rows, notes, records))
    return paths
