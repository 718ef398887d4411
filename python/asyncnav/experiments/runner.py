"""Running experiments: every cell of each one (cached cells skipped), then its tables,
tests and figure, and a summary of all of them."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from asyncnav.experiments.cells import CellRun, cell_path, fly_cell, pilot_identity
from asyncnav.experiments.conditions import EXPERIMENTS, Model, default_models
from asyncnav.experiments.plots import sweep_figure, table_figure
from asyncnav.experiments.report import performance_loss, row, write_report
from asyncnav.files import write_text_atomically
from asyncnav.pilots import make_pilot


def experiment_names(name: str) -> list[str]:
    """The experiments ``name`` stands for ("all": every one, in the paper's order)."""
    if name == "all":
        return list(EXPERIMENTS)
    if name not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {[*EXPERIMENTS, 'all']}, got {name!r}")
    return [name]


def run_experiments(
    name: str,
    run: CellRun,
    out: str | Path,
    models: Sequence[Model] | None = None,
    progress: bool | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, dict[str, Path]]:
    """Fly every cell of experiment ``name`` ("table1" | "fig4-speed" | "fig4-density" |
    "all") under ``run`` with ``models`` (default: :func:`default_models`), keeping each
    cell in ``out``/cells (a cell already there with the same provenance is not flown again),
    then write each experiment's results.csv, results.json, significance.csv, table.md and
    figure.png under ``out``/<experiment>, and ``out``/summary.md. Returns the files written,
    by experiment and kind."""
    from asyncnav.models.io import shipped_policies

    out = Path(out)
    names = experiment_names(name)
    if progress is None:
        progress = sys.stderr.isatty()
    plan = []
    for exp_name in names:
        if models:
            chosen, notes = list(models), []
        else:
            chosen, notes = default_models(exp_name, set(shipped_policies()))
        _check_distinct(chosen)
        plan.append((EXPERIMENTS[exp_name], chosen, notes))
    cells = sum(len(exp.conditions_for(m)) for exp, chosen, _ in plan for m in chosen)
    from tqdm import tqdm

    bar = tqdm(total=cells, desc="cells", unit="cell", disable=not progress)
    say = bar.write if progress else log
    pilots: dict[Model, object] = {}
    identities: dict[Model, dict] = {}
    written: dict[str, dict[str, Path]] = {}
    summary: list[str] = []
    walls: dict[Path, float] = {}  # each cell once, though experiments share some
    done = 0
    for experiment, chosen, notes in plan:
        records = []
        for model in chosen:
            if model not in pilots:
                pilots[model] = make_pilot(model.source, shield=model.shield)
                identities[model] = pilot_identity(model.source, pilots[model])
            for condition in experiment.conditions_for(model):
                record, flown = fly_cell(
                    pilots[model], model, condition, run, out, identities[model], progress
                )
                done += 1
                bar.update()
                s = record["summary"]
                how = f"flown in {record['wall_s']:.0f} s" if flown else "cached"
                say(
                    f"[{done}/{cells}] {experiment.name} | {model.label} | {condition.key}: "
                    f"success {s['success_rate']:.1%}, speed {s['mean_speed']:.2f} m/s ({how})"
                )
                records.append(record)
                walls[cell_path(out, model, condition)] = record["wall_s"]
        paths = write_report(out, experiment, records, notes)
        rows = [row(r) for r in records]
        figure = out / experiment.name / "figure.png"
        if experiment.x is None:
            table_figure(experiment, performance_loss(rows), figure)
        else:
            sweep_figure(experiment, rows, figure)
        paths["figure"] = figure
        written[experiment.name] = paths
        picture = f"![{experiment.name}]({experiment.name}/figure.png)"
        summary += [paths["markdown"].read_text(), picture, ""]
        summary += _timing_lines(records)
    bar.close()
    head = [
        "# Experiments",
        "",
        f"{len(walls)} cells, {sum(walls.values()) / 60:.1f} min of flying in all (the sum of "
        "each cell's wall time when it was flown; a cached cell keeps its own).",
        "",
    ]
    write_text_atomically(out / "summary.md", "\n".join(head + summary) + "\n")
    return written


def _check_distinct(models: Sequence[Model]) -> None:
    """ValueError when two models would share a cell file (labels alike but for case and
    punctuation): each would overwrite the other's cells."""
    seen: dict[str, str] = {}
    for m in models:
        if m.key in seen:
            raise ValueError(
                f"models {seen[m.key]!r} and {m.label!r} would share the cell files of "
                f"{m.key!r}: give them labels that differ in letters or digits"
            )
        seen[m.key] = m.label


def _timing_lines(records: Sequence[dict]) -> list[str]:
    """Wall time and env-steps/s of each cell of an experiment, for the summary."""
    lines = ["| model | condition | wall s | env-steps/s |", "|---|---|---|---|"]
    for r in records:
        p = r["provenance"]
        c = p["condition"]
        rate = r["env_steps"] / max(r["wall_s"], 1e-9)
        lines.append(
            f"| {p['model']['label']} | {c['density']:g} /m^2, {c['speed']:g} m/s, "
            f"{p['perception_hz']:g} Hz {p['timing']} | {r['wall_s']:.1f} | {rate:,.0f} |"
        )
    return lines + [""]
