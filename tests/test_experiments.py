"""The experiment harness: its statistics against closed forms and brute force, its cells
against evaluate(), its cache (reused only for the same provenance, never half written), and
its files (CSV, JSON, markdown, PNG) through the command line."""

from __future__ import annotations

import csv
import json
import math
from itertools import product

import numpy as np
import pytest
from scipy.special import comb

from asyncnav.cli import main
from asyncnav.evaluation import evaluate
from asyncnav.experiments import EXPERIMENTS, CellRun, Model, parse_model, run_experiments
from asyncnav.experiments import cells as cells_module
from asyncnav.experiments.cells import results_of
from asyncnav.experiments.conditions import Condition, default_models
from asyncnav.experiments.report import performance_loss
from asyncnav.experiments.stats import (
    holm_adjusted,
    mcnemar_test,
    mean_interval,
    two_proportion_test,
    wilson_interval,
)
from asyncnav.pilots import GapFollower
from asyncnav.spec import Outcome


@pytest.mark.parametrize("k,n", [(0, 10), (3, 10), (93, 100), (1000, 1000)])
def test_wilson_interval_is_the_closed_form(k, n):
    z = 1.959963984540054
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    low, high = wilson_interval(k, n)
    assert low == pytest.approx(max(0.0, centre - half), abs=1e-9)
    assert high == pytest.approx(min(1.0, centre + half), abs=1e-9)


def test_two_proportion_test_is_the_pooled_z_test():
    z, p = two_proportion_test(90, 100, 75, 100)
    pooled = 165 / 200
    expect = (0.9 - 0.75) / math.sqrt(pooled * (1 - pooled) * (2 / 100))
    assert z == pytest.approx(expect)
    assert p == pytest.approx(math.erfc(abs(expect) / math.sqrt(2)))
    assert two_proportion_test(5, 5, 7, 7) == (0.0, 1.0)


def test_mcnemar_is_the_exact_binomial_on_discordant_pairs():
    rng = np.random.default_rng(0)
    a, b = rng.random(60) < 0.8, rng.random(60) < 0.6
    only_a, only_b, p = mcnemar_test(a, b)
    assert only_a == int(np.sum(a & ~b)) and only_b == int(np.sum(~a & b))
    n, k = only_a + only_b, min(only_a, only_b)
    brute = min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2**n)
    assert p == pytest.approx(brute)
    assert mcnemar_test(a, a) == (0, 0, 1.0)


def test_mean_interval_covers_the_mean():
    low, high = mean_interval(np.array([2.0, 2.2, 2.4, 2.6]))
    assert low < 2.3 < high
    assert math.isnan(mean_interval(np.array([1.0]))[0])


def test_models_parse_and_default_to_what_is_shipped():
    m = parse_model("ours=runs/a.pt@sync")
    assert (m.label, m.source, m.slow_timing, m.ideal_only) == ("ours", "runs/a.pt", "sync", False)
    assert parse_model("planner").oracle and parse_model("kinodynamic").oracle
    assert parse_model("x.pt@ideal").ideal_only and not parse_model("mapping").oracle
    for bad in ("=", "a=b@fast"):
        with pytest.raises(ValueError):
            parse_model(bad)
    rows, notes = default_models("table1", {"proposed"})
    assert [r.source for r in rows] == ["proposed", "mapping", "kinodynamic"]
    assert any("YOPO" in n for n in notes) and any("sync" in n for n in notes)
    assert not any("no-tem" in n or "ideal" in n for n in notes)  # not rows of Table I
    lines, _ = default_models("fig4-speed", {"proposed", "ideal", "no-tem", "sync"})
    assert [m.source for m in lines[:4]] == ["proposed", "ideal", "no-tem", "sync"]
    assert lines[1].fig4_condition(0.25, 4.0).ideal and lines[3].slow_timing == "sync"
    assert lines[-1].oracle and "mapping" not in [m.source for m in lines]


def test_conditions_are_the_papers():
    table = EXPERIMENTS["table1"].conditions_for(Model("m", "gap"))
    assert [(c.density, c.speed, c.rate_hz) for c in table] == [(0.2, 2.5, 100.0), (0.2, 2.5, 10.0)]
    speeds = EXPERIMENTS["fig4-speed"].conditions_for(Model("m", "gap"))
    assert [c.speed for c in speeds] == [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
    assert {c.density for c in speeds} == {0.25}
    densities = EXPERIMENTS["fig4-density"].conditions_for(Model("m", "gap"))
    assert [c.density for c in densities] == [0.1, 0.15, 0.2, 0.25, 0.3]
    assert {c.speed for c in densities} == {4.0}
    assert Model("m", "x", "sync").timing_at(Condition(0.2, 2.5, 10.0)) == ("sync", 10.0)
    assert Model("m", "x", "sync").timing_at(Condition(0.2, 2.5, 100.0)) == ("ideal", 100.0)


MODELS = [Model("gap", "gap"), Model("gap held", "gap", "sync")]


def holm_rejects(p_values, alpha):
    """Holm's step-down procedure itself: walk the p-values from the smallest, rejecting the
    k-th (from 0) of m while it is below alpha / (m - k); stop at the first that is not."""
    order = sorted(range(len(p_values)), key=lambda i: p_values[i])
    rejected = set()
    for k, i in enumerate(order):
        if p_values[i] >= alpha / (len(order) - k):
            break
        rejected.add(i)
    return rejected


def test_holm_adjusted_p_values_reject_what_the_step_down_procedure_rejects():
    rng = np.random.default_rng(3)
    for _ in range(50):
        p_values = list(rng.random(rng.integers(1, 9)) ** 3)
        adjusted = holm_adjusted(p_values)
        assert all(a >= p for a, p in zip(adjusted, p_values, strict=True))
        for alpha in (0.001, 0.01, 0.05, 0.2):
            got = {i for i, a in enumerate(adjusted) if a < alpha}
            assert got == holm_rejects(p_values, alpha), (p_values, alpha)
    # No test (nan) stays nan and is not counted: one p of 0.02 alone keeps its value.
    assert holm_adjusted([0.02, math.nan])[0] == pytest.approx(0.02)
    assert math.isnan(holm_adjusted([0.02, math.nan])[1])
    assert holm_adjusted([0.4, 0.3]) == [0.6, 0.6] and holm_adjusted([]) == []


def test_table1_cells_match_evaluate_and_are_reused_only_for_the_same_run(tmp_path, monkeypatch):
    run = CellRun(trials=6, seed=3, lidar="grid")
    lines = []
    written = run_experiments("table1", run, tmp_path, MODELS, progress=False, log=lines.append)
    assert all("flown" in line for line in lines) and len(lines) == 4
    data = json.loads(written["table1"]["json"].read_text())
    by = {(r["model"], r["perception_hz"]): r for r in data["rows"]}
    for (label, timing), hz in product((("gap", "async"), ("gap held", "sync")), (100.0, 10.0)):
        expected = evaluate(
            GapFollower(),
            trials=6,
            seed=3,
            density=0.2,
            speed=2.5,
            timing="ideal" if hz == 100 else timing,
            perception_hz=hz,
            lidar="grid",
        )
        got = by[(label, hz)]
        assert got["success"] == pytest.approx(expected["success_rate"]), (label, hz)
        assert got["mean_speed"] == pytest.approx(expected["mean_speed"]), (label, hz)
        if expected["success_speed"] is None:
            assert math.isnan(got["success_speed"]), (label, hz)
        else:
            assert got["success_speed"] == pytest.approx(expected["success_speed"]), (label, hz)
        assert got["success_low"] <= got["success"] <= got["success_high"]
        assert got["seed"] == 3 and got["lidar"] == "grid" and got["trials"] == 6
    loss = {t["model"]: t for t in data["performance_loss"]}
    high, low = by[("gap", 100.0)], by[("gap", 10.0)]
    assert loss["gap"]["loss_points"] == pytest.approx(100 * (high["success"] - low["success"]))
    # The loss's paired test: McNemar on the model's two cells, trial by trial.
    cells = {
        hz: json.loads((tmp_path / "cells" / "gap" / f"d0.20_v2.50_{hz}hz.json").read_text())
        for hz in (100, 10)
    }
    goal = {hz: results_of(c).outcome == Outcome.GOAL for hz, c in cells.items()}
    assert loss["gap"]["loss_p_mcnemar"] == pytest.approx(mcnemar_test(goal[100], goal[10])[2])
    # Every test of the experiment is adjusted over all of them; significance reads the adjusted p.
    tests = data["significance"]
    want = holm_adjusted([t["p_mcnemar"] for t in tests])
    for t, adjusted in zip(tests, want, strict=True):
        assert t["p"] == t["p_mcnemar"] and t["p_holm"] == pytest.approx(adjusted)
        assert t["significant"] == (t["p_holm"] < 0.05)
    with open(written["table1"]["csv"]) as f:
        assert len(list(csv.DictReader(f))) == 4
    assert "| gap |" in written["table1"]["markdown"].read_text()
    assert written["table1"]["figure"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "summary.md").is_file()

    # The same run again flies nothing; other code or another trial count flies every cell
    # again.
    lines.clear()
    run_experiments("table1", run, tmp_path, MODELS, progress=False, log=lines.append)
    assert all("cached" in line for line in lines)
    assert data["rows"][0]["code_sha256"] == cells_module.code_digest()
    monkeypatch.setattr(cells_module, "code_digest", lambda: "other code")
    lines.clear()
    run_experiments("table1", run, tmp_path, MODELS[:1], progress=False, log=lines.append)
    assert lines and all("flown" in line for line in lines)
    lines.clear()
    run_experiments(
        "table1",
        CellRun(trials=4, seed=3, lidar="grid"),
        tmp_path,
        MODELS[:1],
        progress=False,
        log=lines.append,
    )
    assert all("flown" in line for line in lines)


def test_reports_are_rewritten_from_the_cells_as_they_stand(tmp_path):
    run = CellRun(trials=3, seed=3, lidar="grid")
    run_experiments("table1", run, tmp_path, MODELS, progress=False, log=lambda _: None)
    table = tmp_path / "table1" / "table.md"
    before = table.read_text()
    table.unlink()
    # Another run's trial count: the cells' provenance differs, and none is flown.
    lines = []
    other = CellRun(trials=5, seed=3, lidar="grid")
    run_experiments(
        "table1", other, tmp_path, MODELS, progress=False, log=lines.append, report_only=True
    )
    assert all("cached" in line for line in lines) and table.read_text() == before
    next((tmp_path / "cells").rglob("*.json")).unlink()
    with pytest.raises(FileNotFoundError, match="no readable cell"):
        run_experiments(
            "table1", run, tmp_path, MODELS, progress=False, log=lambda _: None, report_only=True
        )


def test_a_damaged_cell_is_flown_again(tmp_path):
    run = CellRun(trials=3, seed=3, lidar="grid")
    run_experiments("table1", run, tmp_path, MODELS[:1], progress=False, log=lambda _: None)
    cell = next((tmp_path / "cells").rglob("*.json"))
    cell.write_text(cell.read_text()[:50])  # cut short, as a crash might leave a copied file
    lines = []
    run_experiments("table1", run, tmp_path, MODELS[:1], progress=False, log=lines.append)
    assert sum("flown" in line for line in lines) == 1
    json.loads(cell.read_text())  # whole again


def test_performance_loss_pairs_each_models_rates():
    rows = [
        {
            "model": "a",
            "oracle": False,
            "perception_hz": 100.0,
            "success": 0.9,
            "success_low": 0.8,
            "success_high": 0.95,
            "mean_speed": 2.5,
            "trials": 10,
        },
        {
            "model": "a",
            "oracle": False,
            "perception_hz": 10.0,
            "success": 0.7,
            "success_low": 0.6,
            "success_high": 0.8,
            "mean_speed": 2.4,
            "trials": 10,
        },
    ]
    (t,) = performance_loss(rows)
    assert t["loss_points"] == pytest.approx(20.0) and t["speed_low"] == 2.4


def test_the_experiment_command_writes_its_files_and_refuses_a_bad_folder(tmp_path, capsys):
    out = tmp_path / "exp"
    code = main(
        [
            "experiment",
            "fig4-density",
            "--trials",
            "2",
            "--out",
            str(out),
            "--model",
            "gap",
            "--quiet",
        ]
    )
    assert code == 0
    rows = json.loads((out / "fig4-density" / "results.json").read_text())["rows"]
    assert sorted(r["density"] for r in rows) == [0.1, 0.15, 0.2, 0.25, 0.3]
    assert {r["speed"] for r in rows} == {4.0}
    assert (out / "fig4-density" / "figure.png").is_file()
    blocked = tmp_path / "file"
    blocked.write_text("")
    assert main(["experiment", "table1", "--out", str(blocked / "x"), "--model", "gap"]) == 2
    assert "--out" in capsys.readouterr().err


def test_the_summary_holds_every_experiment_in_the_folder_and_counts_shared_cells_once(tmp_path):
    from asyncnav.experiments.runner import write_summary

    cell = {"source": "gap", "model": "gap", "density": 0.25, "speed": 4.0, "timing": "async"}
    for name, rows in (
        ("fig4-speed", [{**cell, "perception_hz": 10.0, "wall_s": 60.0, "env_steps": 6000}]),
        ("fig4-density", [{**cell, "perception_hz": 10.0, "wall_s": 60.0, "env_steps": 6000}]),
        (
            "table1",
            [{**cell, "speed": 2.5, "perception_hz": 100.0, "wall_s": 30.0, "env_steps": 1}],
        ),
    ):
        (tmp_path / name).mkdir()
        (tmp_path / name / "table.md").write_text(f"### {name} table\n")
        (tmp_path / name / "results.json").write_text(json.dumps({"rows": rows}))
    text = write_summary(tmp_path).read_text()
    # All three, in the paper's order, whichever ran last; the shared 4 m/s cell once.
    assert text.index("table1 table") < text.index("fig4-speed table") < text.index("fig4-density")
    assert "2 cells, 1.5 min of flying" in text
