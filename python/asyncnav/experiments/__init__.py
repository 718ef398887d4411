"""The paper's experiments by command: ``asyncnav experiment table1 | fig4-speed |
fig4-density | all``.

- :mod:`.conditions`: what each experiment flies (conditions and default models);
- :mod:`.cells`: one model at one condition, flown through
  :func:`~asyncnav.evaluation.evaluate_trials` and cached on disk with its provenance;
- :mod:`.stats`: Wilson intervals, the two-proportion z-test and McNemar's paired test;
- :mod:`.report` and :mod:`.plots`: CSV, JSON, markdown tables and PNG figures;
- :mod:`.runner`: :func:`run_experiments`, all of it for one or every experiment.
"""

from asyncnav.experiments.cells import CellRun
from asyncnav.experiments.conditions import EXPERIMENTS, Condition, Model, parse_model
from asyncnav.experiments.runner import run_experiments

__all__ = ["EXPERIMENTS", "CellRun", "Condition", "Model", "parse_model", "run_experiments"]
