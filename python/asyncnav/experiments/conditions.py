"""The paper's experiments as data: which conditions each one flies, and which models.

A *condition* is one setting of the task (obstacle density, desired speed, perception rate);
a *model* is a pilot (a policy file, a shipped name or a scripted pilot) with the timing it
flies at a slow (10 Hz) perception rate. A *cell* is one model flown at one condition.

- ``table1`` (the paper's Table I): 0.2 /m^2 and 2.5 m/s, with ideal 100 Hz perception and
  with 10 Hz perception (each model's own slow timing: ``async`` for a model that decides
  every 10 ms on the latest frame, ``sync`` for one that decides once per frame).
- ``fig4-speed`` (Fig. 4(a)): desired speeds 1.0-4.0 m/s at 0.25 /m^2, 10 Hz perception.
- ``fig4-density`` (Fig. 4(b)): densities 0.1-0.3 /m^2 at 4 m/s, 10 Hz perception.

In Fig. 4 each model flies its own setting: the *ideal* model flies with ideal 100 Hz
perception (:attr:`Model.fig4_timing`), every other one at 10 Hz with its slow timing.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Perception rates of Table I's two columns, Hz.
HIGH_RATE_HZ = 100.0
LOW_RATE_HZ = 10.0
#: Fig. 4's fixed density (the speed sweep) and fixed speed (the density sweep).
FIG4_DENSITY = 0.25
FIG4_SPEED = 4.0
FIG4_SPEEDS = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)
FIG4_DENSITIES = (0.1, 0.15, 0.2, 0.25, 0.3)
TABLE1_DENSITY = 0.2
TABLE1_SPEED = 2.5


@dataclass(frozen=True)
class Condition:
    """One setting of the task: ``density`` prisms per m^2, desired ``speed`` m/s, and the
    perception rate ``rate_hz`` (100: ideal, a new frame every control step, no latency)."""

    density: float
    speed: float
    rate_hz: float

    @property
    def ideal(self) -> bool:
        return self.rate_hz >= HIGH_RATE_HZ

    @property
    def key(self) -> str:
        """A file-name-safe name, e.g. ``d0.20_v2.50_10hz``."""
        return f"d{self.density:.2f}_v{self.speed:.2f}_{self.rate_hz:g}hz"


@dataclass(frozen=True)
class Model:
    """A line of a figure or a row of a table: ``label``; ``source`` for
    :func:`~asyncnav.pilots.make_pilot` (a policy file, "pretrained", a shipped model's name,
    or a scripted pilot: "kinodynamic", "planner", "mapping", "gap"); ``slow_timing``:
    "async" or "sync", how it flies at a slow perception rate; ``ideal_only``: it flies with
    ideal perception in Fig. 4 (the paper's *Ideal Case*); ``oracle``: it reads the true world
    (marked so in every table); ``shield``: its actions pass through the safety shield."""

    label: str
    source: str
    slow_timing: str = "async"
    ideal_only: bool = False
    oracle: bool = False
    shield: bool = False

    def __post_init__(self) -> None:
        if self.slow_timing not in ("async", "sync"):
            raise ValueError(f"slow_timing must be 'async' or 'sync', got {self.slow_timing!r}")

    @property
    def key(self) -> str:
        """A file-name-safe name derived from the label."""
        safe = "".join(c if c.isalnum() else "-" for c in self.label.lower())
        return "-".join(part for part in safe.split("-") if part)

    def timing_at(self, condition: Condition) -> tuple[str, float]:
        """(timing, perception Hz) this model flies at ``condition``."""
        if condition.ideal:
            return "ideal", HIGH_RATE_HZ
        return self.slow_timing, condition.rate_hz

    def fig4_condition(self, density: float, speed: float) -> Condition:
        """The condition this model flies at a point of a Fig. 4 sweep."""
        return Condition(density, speed, HIGH_RATE_HZ if self.ideal_only else LOW_RATE_HZ)


def oracle_marked(label: str, oracle: bool, mark: str = "(oracle)") -> str:
    """``label`` with ``mark`` added for an oracle row, unless the label says so already."""
    return f"{label} {mark}" if oracle and "oracle" not in label.lower() else label


@dataclass(frozen=True)
class Experiment:
    """A named experiment: its ``conditions`` for a model (:meth:`conditions_for`), the
    variable its plot's x axis sweeps (``x``: "speed" | "density" | None for a table)."""

    name: str
    title: str
    x: str | None

    def conditions_for(self, model: Model) -> list[Condition]:
        if self.name == "table1":
            return [
                Condition(TABLE1_DENSITY, TABLE1_SPEED, HIGH_RATE_HZ),
                Condition(TABLE1_DENSITY, TABLE1_SPEED, LOW_RATE_HZ),
            ]
        if self.name == "fig4-speed":
            return [model.fig4_condition(FIG4_DENSITY, v) for v in FIG4_SPEEDS]
        return [model.fig4_condition(d, FIG4_SPEED) for d in FIG4_DENSITIES]


EXPERIMENTS: dict[str, Experiment] = {
    "table1": Experiment(
        "table1",
        f"Table I: success at {TABLE1_DENSITY} /m^2 and {TABLE1_SPEED} m/s, 100 Hz vs 10 Hz "
        "perception",
        None,
    ),
    "fig4-speed": Experiment(
        "fig4-speed", f"Fig. 4(a): success against desired speed at {FIG4_DENSITY} /m^2", "speed"
    ),
    "fig4-density": Experiment(
        "fig4-density",
        f"Fig. 4(b): success against obstacle density at {FIG4_SPEED} m/s",
        "density",
    ),
}


#: The scripted rows, with one label each so that their cached cells are shared between
#: experiments. Table I flies both; Fig. 4 the oracle only, as a reference line beside the
#: paper's four models: the mapping planner flies about 15 times slower than the learned
#: policy, and its 11 sweep points would triple ``experiment all`` (``--model`` picks the
#: lines, it among them).
MAPPING_PLANNER = Model("Mapping planner (EGO-Planner-v2 class)", "mapping")
ORACLE = Model("Kinodynamic planner (oracle)", "kinodynamic", oracle=True)
#: The scripted pilots that read the true world: their rows are oracles.
PRIVILEGED = frozenset({"planner", "kinodynamic"})


def default_models(experiment: str, shipped: set[str]) -> tuple[list[Model], list[str]]:
    """The models an experiment flies unless told otherwise, and a note for each row of the
    paper it cannot fill. ``shipped``: the names of the policy files this build ships
    (:func:`asyncnav.models.io.shipped_policies`)."""
    notes: list[str] = []
    learned: list[Model] = []
    table1 = experiment == "table1"
    # (shipped file, label, slow timing, ideal-only, a row of Table I): the paper's Table I
    # has the proposed model and the synchronous end-to-end one (NavRL's setting); Fig. 4 all.
    fig4 = (
        ("proposed", "Proposed (async, TEM)", "async", False, True),
        ("ideal", "Ideal Case (100 Hz perception)", "async", True, False),
        ("no-tem", "Ablation (async, no TEM)", "async", False, False),
        ("sync", "Baseline (sync, 10 Hz decisions)", "sync", False, True),
    )
    for name, label, timing, ideal, in_table1 in fig4:
        if table1 and not in_table1:
            continue
        if name not in shipped:
            notes.append(f"{label}: no trained policy file '{name}' in this build")
            continue
        learned.append(Model(label, name, timing, ideal_only=ideal))
    if table1:
        notes.append("YOPO: no fair counterpart in asyncnav, row left empty")
        return learned + [MAPPING_PLANNER, ORACLE], notes
    return learned + [ORACLE], notes


def parse_model(text: str) -> Model:
    """A model from ``LABEL=SOURCE[@TIMING]`` or ``SOURCE[@TIMING]``; TIMING is "async",
    "sync" or "ideal" (ideal: flies with ideal perception in Fig. 4). The privileged
    planners' sources (:data:`PRIVILEGED`) are marked as oracles."""
    label, _, rest = text.rpartition("=")
    source, _, timing = rest.partition("@")
    if not source:
        raise ValueError(f"a model is LABEL=SOURCE[@TIMING] or SOURCE[@TIMING], got {text!r}")
    timing = timing or "async"
    if timing not in ("async", "sync", "ideal"):
        raise ValueError(f"a model's timing is async, sync or ideal, got {timing!r} in {text!r}")
    return Model(
        label or (source if timing == "async" else f"{source}@{timing}"),
        source,
        "async" if timing == "ideal" else timing,
        ideal_only=timing == "ideal",
        oracle=source in PRIVILEGED,
    )
