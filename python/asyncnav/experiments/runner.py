"""Running experiments: every cell of each one (cached cells skipped), then its tables,
tests and figure, and a summary of all of them."""

from __future__ import annotations

import json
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
    report_only: bool = False,
) -> dict[str, dict[str, Path]]:
    """Fly every cell of experiment ``name`` ("table1" | "fig4-speed" | "fig4-density" |
    "all") under ``run`` with ``models`` (default: :func:`default_models`), keeping each
    cell in ``out``/cells (a cell already there with the same provenance is not flown again),
    then write each experiment's results.csv, results.json, significance.csv, table.md and
    figure.png under ``out``/<experiment>, and ``out``/summary.md of every experiment whose
    results ``out`` holds. With ``report_only`` no cell is flown: the reports are written
    from the cells in ``out`` as they stand, whatever build flew them (each cell's provenance
    says which), and a missing cell is a FileNotFoundError. Returns the files written, by
    experiment and kind."""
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
    done = 0
    for experiment, chosen, notes in plan:
        records = []
        for model in chosen:
            if model not in pilots and not report_only:
                pilots[model] = make_pilot(model.source, shield=model.shield)
                identities[model] = pilot_identity(model.source, pilots[model])
            for condition in experiment.conditions_for(model):
                if report_only:
                    record, flown = stored_cell(cell_path(out, model, condition)), False
                else:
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
        paths = write_report(out, experiment, records, notes)
        rows = [row(r) for r in records]
        figure = out / experiment.name / "figure.png"
        if experiment.x is None:
            table_figure(experiment, performance_loss(rows, records), figure)
        else:
            sweep_figure(experiment, rows, figure)
        paths["figure"] = figure
        written[experiment.name] = paths
    bar.close()
    write_summary(out)
    return written


def stored_cell(path: Path) -> dict:
    """The cell record at ``path`` as it stands; FileNotFoundError naming it if it is missing
    or unreadable (a report can only be written from cells that were flown)."""
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise FileNotFoundError(
            f"no readable cell at {path} ({e}): fly it first (the same command without "
            "--report-only)"
        ) from e
    return record


def write_summary(out: Path) -> Path:
    """``out``/summary.md: every experiment whose results ``out`` holds (those of an earlier
    run of another experiment included), in the paper's order, with each cell's wall time;
    cells that experiments share are counted once."""
    summary: list[str] = []
    walls: dict[tuple, float] = {}
    for name in EXPERIMENTS:
        folder = out / name
        if not (folder / "table.md").exists() or not (folder / "results.json").exists():
            continue
        rows = json.loads((folder / "results.json").read_text())["rows"]
        for r in rows:
            walls[
                (r["source"], r["model"], r["density"], r["speed"], r["perception_hz"], r["timing"])
            ] = r["wall_s"]
        summary += [(folder / "table.md").read_text(), f"![{name}]({name}/figure.png)", ""]
        summary += _timing_lines(rows)
    head = [
        "# Experiments",
        "",
        f"{len(walls)} cells, {sum(walls.values()) / 60:.1f} min of flying in all (the sum of "
        "each cell's wall time when it was flown; a cached cell keeps its own).",
        "",
    ]
    path = out / "summary.md"
    write_text_atomically(path, "\n".join(head + summary) + "\n")
    return path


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


def _timing_lines(rows: Sequence[dict]) -> list[str]:
    """Wall time and env-steps/s of each cell of an experiment (its results rows), for the
    summary."""
    lines = ["| model | condition | wall s | env-steps/s |", "|---|---|---|---|"]
    for r in rows:
        rate = r["env_steps"] / max(r["wall_s"], 1e-9)
        lines.append(
            f"| {r['model']} | {r['density']:g} /m^2, {r['speed']:g} m/s, "
            f"{r['perception_hz']:g} Hz {r['timing']} | {r['wall_s']:.1f} | {rate:,.0f} |"
        )
    return lines + [""]
