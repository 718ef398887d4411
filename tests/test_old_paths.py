"""The old import paths under asyncnav.training: same objects as the new paths, and a
DeprecationWarning that names the new path and points at the importing line."""

from __future__ import annotations

import importlib
import sys
import warnings

import pytest

import asyncnav.learning
import asyncnav.learning.imitation

MOVED = {
    "asyncnav.training.ppo": ("asyncnav.learning.ppo", "PPOLearner"),
    "asyncnav.training.rollout": ("asyncnav.learning.rollout", "RolloutCollector"),
    "asyncnav.training.trainer": ("asyncnav.learning.trainer", "Trainer"),
    "asyncnav.training.refine": ("asyncnav.learning.refine", "refine"),
    "asyncnav.training.imitation": ("asyncnav.learning.imitation", "imitate"),
    "asyncnav.training.checkpoint": ("asyncnav.checkpoint", "save_checkpoint"),
    "asyncnav.training.config_io": ("asyncnav.learning.config_files", "read_config_file"),
    "asyncnav.training.work_dir": ("asyncnav.learning.work_dir", "claim_work_dir"),
    "asyncnav.training.expert": ("asyncnav.pilots.gap", "GapFollower"),
    "asyncnav.training.planner": ("asyncnav.pilots.planner", "ForestPlanner"),
    "asyncnav.training.pilots": ("asyncnav.pilots", "scripted_pilot"),
    "asyncnav.training.evaluate": ("asyncnav.evaluation.evaluate", "evaluate"),
    "asyncnav.training.diagnostics": ("asyncnav.evaluation.diagnostics", "disagreement"),
    "asyncnav.training.policy_io": ("asyncnav.models.io", "load_policy"),
}


def _fresh_import(name: str):
    """Import ``name`` anew (so that its import-time warning is raised again)."""
    sys.modules.pop(name, None)
    return importlib.import_module(name)


@pytest.mark.parametrize("old", sorted(MOVED))
def test_an_old_module_path_warns_once_and_gives_the_new_objects(old):
    new, name = MOVED[old]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        module = _fresh_import(old)
        obj = getattr(module, name)
    deprecations = [w for w in caught if issubclass(w.category, DeprecationWarning)]
    assert len(deprecations) == 1, [str(w.message) for w in deprecations]
    assert f"import it from {new}" in str(deprecations[0].message)
    # Attributed to the importing line (here), not to the shim or the import machinery.
    assert deprecations[0].filename == __file__
    assert obj is getattr(importlib.import_module(new), name)
    assert name in dir(module)
    with pytest.raises(AttributeError, match=f"module '{old}' has no attribute"):
        module.no_such_name  # noqa: B018


def test_the_old_private_imitation_names_resolve_to_the_public_ones():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        old = _fresh_import("asyncnav.training.imitation")
    new = asyncnav.learning.imitation
    assert old._Rollout is new.Rollout and old._Dataset is new.Dataset
    assert old._collect_in_workers is new.collect_in_workers
    assert old._collect_worker is new.collect_worker and old._FIELDS is new.FIELDS


def test_the_old_package_exports_warn_and_resolve_to_asyncnav_learning():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        from asyncnav.training import PPOConfig, compute_gae
    messages = [str(w.message) for w in caught if issubclass(w.category, DeprecationWarning)]
    # One warning per name, though the import machinery looks each name up twice.
    assert messages == [
        "asyncnav.training.PPOConfig is deprecated; import it from asyncnav.learning",
        "asyncnav.training.compute_gae is deprecated; import it from asyncnav.learning",
    ]
    assert PPOConfig is asyncnav.learning.PPOConfig
    assert compute_gae is asyncnav.learning.compute_gae
    with pytest.raises(AttributeError):
        importlib.import_module("asyncnav.training").no_such_name  # noqa: B018


def test_the_old_evaluate_module_still_serves_policy_action():
    from asyncnav.pilots.learned import policy_action

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        assert _fresh_import("asyncnav.training.evaluate").policy_action is policy_action
