"""The asyncnav command line, end to end on tiny budgets, against the library it calls."""

import json
from pathlib import Path

import pytest
import torch

from asyncnav import load_policy
from asyncnav.cli import main
from asyncnav.evaluation.evaluate import evaluate
from asyncnav.models import TEMPolicy
from asyncnav.models.io import save_policy
from asyncnav.pilots import SCRIPTED, ForestPlanner, GapFollower, LearnedPilot, ShieldedPilot
from asyncnav.safety import SafetyShield
from asyncnav.spec import NAV_DEFAULTS

RATES = ("success_rate", "collision_rate", "limit_rate", "timeout_rate")


def eval_output(capsys, args):
    """Run ``asyncnav eval`` with ``args``; its exit status and the JSON it printed, whose
    sensor is checked here (the --lidar flag's, else the env's default) and whose record of
    the run (policy and seed) is checked and left out."""
    code = main(["eval", *args])
    printed = json.loads(capsys.readouterr().out)
    if code == 0:
        run = printed.pop("run")
        assert run["policy"] == args[args.index("--policy") + 1]
        seed = int(args[args.index("--seed") + 1]) if "--seed" in args else 12345
        assert run["seed"] == seed
        scripted = run["policy"] in SCRIPTED
        assert (run["policy_sha256"] is None) == scripted
        sensor = printed["sensor"]
        lidar = args[args.index("--lidar") + 1] if "--lidar" in args else NAV_DEFAULTS["lidar"]
        assert sensor["lidar"] == lidar
        assert tuple(sensor["lidar_offset"]) == NAV_DEFAULTS["lidar_offset"]
    return code, printed


def assert_counts_add_up(result):
    """Each rate is a whole number of the trials, and goal, collision, limit and timeout
    together account for every trial."""
    trials = result["trials"]
    counts = [result[k] * trials for k in RATES]
    assert all(abs(c - round(c)) < 1e-9 for c in counts), result
    assert sum(round(c) for c in counts) == trials, result


@pytest.mark.slow
def test_fly_writes_the_pictures(tmp_path, capsys):
    assert main(["fly", "--seed", "3", "--out", str(tmp_path), "--density", "0.1"]) == 0
    assert (tmp_path / "flight.png").stat().st_size > 0
    assert (tmp_path / "flight.gif").stat().st_size > 0
    assert "outcome=" in capsys.readouterr().out


def test_fly_passes_its_flags_on_and_prints_the_result(tmp_path, capsys, monkeypatch):
    import asyncnav.evaluation.flights as flights

    calls = []

    def fake_fly(pilot, **kwargs):
        calls.append((pilot, kwargs))
        return {"outcome": "goal", "steps": 7, "return": 1.5, "frame": None}

    monkeypatch.setattr(flights, "fly", fake_fly)
    argv = ["fly", "--policy", "gap", "--seed", "5", "--timing", "sync", "--speed", "3.5"]
    argv += ["--lidar", "mid360", "--trunk", "cylinder"]
    assert main([*argv, "--density", "0.3", "--out", str(tmp_path), "--shield"]) == 0
    ((pilot, kwargs),) = calls
    assert isinstance(pilot, ShieldedPilot) and isinstance(pilot.pilot, GapFollower)
    assert Path(kwargs.pop("out_dir")) == tmp_path
    assert kwargs == dict(
        seed=5,
        timing="sync",
        v_des=3.5,
        density=0.3,
        lidar="mid360",
        trunk="cylinder",
        dynamic_obstacles=0,
    )
    out = capsys.readouterr().out
    assert "sync perception, 3.5 m/s, scripted gap follower, with the safety shield" in out
    assert "outcome=goal steps=7 return=1.500" in out
    calls.clear()
    assert main(["fly", "--out", str(tmp_path)]) == 0
    ((pilot, kwargs),) = calls  # the defaults: the shipped policy, async, 2.5 m/s, 0.2 /m^2
    assert isinstance(pilot, LearnedPilot) and pilot.policy.use_tem
    assert kwargs["seed"] == 0 and kwargs["timing"] == "async"
    assert (kwargs["v_des"], kwargs["density"]) == (2.5, 0.2)


def test_a_short_flight_writes_its_pictures(tmp_path):
    """The pictures the fly command writes, from a 2 m flight: the flight's figure as PNG and a GIF
    of a frame every 5 control steps (the first, those, and the last)."""
    from PIL import Image

    from asyncnav.evaluation.flights import fly

    result = fly(GapFollower(), seed=3, out_dir=tmp_path, density=0.0, path_length=2.0)
    assert result["outcome"] == "goal" and 0 < result["steps"] < 300
    with Image.open(tmp_path / "flight.png") as png:
        assert png.size == result["frame"].shape[1::-1]
    with Image.open(tmp_path / "flight.gif") as gif:
        assert gif.n_frames == len(range(0, result["steps"], 5)) + 1
        # The animation is its own, smaller figure (map and clock), big enough to read.
        assert min(gif.size) >= 300 and len(gif.convert("RGB").getcolors(1 << 16)) > 8


def test_train_then_eval_reports_what_evaluate_gives(tmp_path, capsys):
    from asyncnav.checkpoint import load_checkpoint

    run = tmp_path / "run"
    config = tmp_path / "tiny.json"
    config.write_text('{"rollout_steps": 8, "hidden_dims": [32], "num_envs": 4, "seed": 9}')
    args = ["train", "--config", str(config), "--out", str(run), "--envs", "2"]
    args += ["--stage1-steps", "16", "--stage2-steps", "16"]
    assert main(args) == 0
    assert f"checkpoint: {run / 'checkpoint.pt'}" in capsys.readouterr().out
    saved = load_checkpoint(run / "checkpoint.pt")
    # The file's fields, the flags over them: one 2 x 8-step update per stage.
    assert saved["config"]["rollout_steps"] == 8 and saved["config"]["seed"] == 9
    assert saved["config"]["num_envs"] == 2 and saved["config"]["hidden_dims"] == (32,)
    assert (saved["updates"], saved["stage"], saved["stage_steps"]) == (2, 1, [16, 16])
    assert json.loads((run / "config.json").read_text())["num_envs"] == 2
    assert main(args + ["--resume"]) == 0  # nothing left to train: returns at once
    capsys.readouterr()
    assert load_checkpoint(run / "checkpoint.pt")["updates"] == 2
    out = tmp_path / "result.json"
    # Every flag away from its default, so that one passed on wrongly changes the result
    # (mean_speed follows the speed, the flown path the perception rate, the worlds the seed;
    # sync timing: one decision per perception period, a tenth of the control steps).
    flags = dict(trials=3, density=0.15, speed=3.0, timing="sync", perception_hz=12.0, seed=3)
    code, printed = eval_output(
        capsys,
        [
            "--policy",
            str(run / "checkpoint.pt"),
            *(x for k, v in flags.items() for x in (f"--{k.replace('_', '-')}", str(v))),
            "--json",
            str(out),
        ],
    )
    assert code == 0
    written = json.loads(out.read_text())
    assert written.pop("run")["density"] == 0.15
    # The result names what flew: the default LiDAR, the timing and rate of the flags.
    sensor = written["sensor"]
    assert (sensor["lidar"], sensor["timing"], sensor["perception_hz"]) == (
        NAV_DEFAULTS["lidar"],
        "sync",
        12.0,
    )
    assert written == printed
    assert written.pop("action") == "mean"  # a PPO checkpoint flies its Beta's mean
    assert written == evaluate(load_policy(run / "checkpoint.pt"), **flags)
    assert written["trials"] == 3
    assert_counts_add_up(written)


def test_refine_writes_a_policy_that_records_its_recipe(tmp_path, capsys):
    from asyncnav.models.io import policy_provenance

    out = tmp_path / "refined.pt"
    tiny = ["--rounds", "1", "--envs", "2", "--steps", "40", "--gradient-steps", "3"]
    assert main(["refine", "--out", str(out), *tiny]) == 0
    assert f"policy: {out}" in capsys.readouterr().out
    steps, recipe = policy_provenance(out)
    start_steps, start_recipe = policy_provenance("pretrained")
    assert steps == start_steps + 2 * 2 * 40  # one round, flown async and ideal
    assert recipe.startswith(start_recipe) and '"rounds": 1' in recipe
    assert load_policy(out).use_tem
    assert main(["refine", "--out", str(out), "--rounds", "0"]) == 2
    assert "rounds" in capsys.readouterr().err


def test_a_missing_policy_file_is_a_clear_error(capsys, tmp_path):
    assert main(["eval", "--policy", str(tmp_path / "none.pt"), "--trials", "2"]) == 2
    assert "none.pt" in capsys.readouterr().err
    assert main(["fly", "--pilot", str(tmp_path / "gone.pt"), "--out", str(tmp_path)]) == 2
    assert "gone.pt" in capsys.readouterr().err


def test_the_pretrained_policy_ships_and_flies(capsys):
    policy = load_policy("pretrained")
    assert policy.use_tem and not policy.training
    code, result = eval_output(
        capsys, ["--policy", "pretrained", "--trials", "2", "--density", "0.1"]
    )
    assert code == 0
    # The CLI's defaults: async 10 Hz perception, 2.5 m/s, the evaluation worlds of seed 12345.
    assert result == evaluate(policy, trials=2, density=0.1, seed=12345)


@pytest.mark.slow
@pytest.mark.parametrize(
    "pilot, name", [("gap", "scripted gap follower"), ("planner", "privileged forest planner")]
)
def test_fly_with_a_scripted_pilot(tmp_path, capsys, pilot, name):
    assert main(["fly", "--pilot", pilot, "--out", str(tmp_path), "--density", "0.1"]) == 0
    out = capsys.readouterr().out
    assert name in out
    assert (tmp_path / "flight.png").stat().st_size > 0
    if pilot == "planner":
        assert "outcome=goal" in out


def test_eval_the_planner_reports_what_evaluate_gives(tmp_path, capsys):
    out = tmp_path / "planner.json"
    args = ["--policy", "planner", "--trials", "4", "--seed", "3", "--timing", "ideal"]
    code, printed = eval_output(capsys, [*args, "--json", str(out)])
    assert code == 0
    result = json.loads(out.read_text())
    assert result.pop("run")["policy_sha256"] is None
    assert result == printed
    assert result == evaluate(ForestPlanner(), trials=4, seed=3, timing="ideal")
    assert "shield_rate" not in result
    assert_counts_add_up(result)


def test_eval_with_the_shield_reports_what_evaluate_gives(capsys):
    args = ["--policy", "planner", "--shield", "--trials", "2", "--seed", "777"]
    code, result = eval_output(capsys, args)
    assert code == 0
    assert result == evaluate(ForestPlanner(), trials=2, seed=777, shield=SafetyShield())
    assert 0.0 <= result["shield_rate"] < 0.5
    assert_counts_add_up(result)


def test_eval_with_a_fixed_aoi_flies_the_policy_fed_that_age(capsys):
    args = ["--policy", "pretrained", "--fixed-aoi", "0.05", "--trials", "2", "--seed", "777"]
    code, result = eval_output(capsys, args)
    assert code == 0 and result.pop("fixed_aoi_s") == 0.05
    pilot = LearnedPilot(load_policy("pretrained"), fixed_aoi=0.05)
    assert result == evaluate(pilot, trials=2, seed=777)


def test_eval_with_the_mean_action_flies_the_betas_mean(capsys):
    args = ["--policy", "pretrained", "--action", "mean", "--trials", "2", "--seed", "777"]
    code, result = eval_output(capsys, args)
    assert code == 0 and result.pop("action") == "mean"
    pilot = LearnedPilot(load_policy("pretrained"), point_action="mean")
    assert result == evaluate(pilot, trials=2, seed=777)


def test_eval_flies_the_point_action_a_policy_file_records(tmp_path, capsys):
    torch.manual_seed(0)
    policy = TEMPolicy(hidden_dims=(32,), feature_frame="heading_offset")
    policy.default_point_action = "mean"
    path = save_policy(policy, tmp_path / "mean.pt", trained_env_steps=1)
    args = ["--policy", str(path), "--trials", "2", "--seed", "777"]
    code, result = eval_output(capsys, args)
    assert code == 0 and result.pop("action") == "mean"
    mean = evaluate(LearnedPilot(load_policy(path), point_action="mean"), trials=2, seed=777)
    assert result == mean
    code, result = eval_output(capsys, [*args, "--action", "mode"])  # the flag overrides it
    assert code == 0 and "action" not in result
    mode = evaluate(LearnedPilot(load_policy(path), point_action="mode"), trials=2, seed=777)
    assert result == mode


def test_eval_refuses_a_mean_action_for_a_scripted_pilot(capsys):
    assert main(["eval", "--policy", "gap", "--action", "mean", "--trials", "1"]) != 0
    assert "no Beta" in capsys.readouterr().err


def test_eval_refuses_a_fixed_aoi_for_a_scripted_pilot(capsys):
    assert main(["eval", "--policy", "gap", "--fixed-aoi", "0", "--trials", "1"]) != 0
    assert "no TEM" in capsys.readouterr().err


@pytest.mark.slow
def test_eval_with_the_shield_reports_how_often_it_stepped_in(tmp_path, capsys):
    out = tmp_path / "shielded.json"
    args = ["eval", "--shield", "--trials", "8", "--seed", "777", "--json", str(out)]
    assert main(args) == 0
    result = json.loads(out.read_text())
    result.pop("run")
    want = evaluate(load_policy("pretrained"), trials=8, seed=777, shield=SafetyShield())
    assert result == want and 0.0 < result["shield_rate"] < 0.5
    assert_counts_add_up(result)
    assert main(["fly", "--shield", "--seed", "3", "--out", str(tmp_path)]) == 0
    assert "with the safety shield" in capsys.readouterr().out


def test_demo_passes_its_flags_on(tmp_path, monkeypatch):
    import asyncnav.demo

    calls = []
    monkeypatch.setattr(asyncnav.demo, "tour", lambda **kwargs: calls.append(kwargs))
    argv = ["demo", "--rays", "100", "--repeats", "4", "--trials", "3", "--out", str(tmp_path)]
    assert main(argv) == 0
    assert calls == [dict(num_rays=100, repeats=4, trials=3, out=str(tmp_path))]


def test_demo_prints_a_row_per_setting_with_the_rates_evaluate_gives(tmp_path, capsys, monkeypatch):
    """The demo's table and pictures with the flights stubbed: each row shows the rates of
    its own evaluation (async or ideal, with or without the shield, the worlds of seed
    12345), and the pictures go to --out."""
    import asyncnav.evaluation as evaluation

    runs, pictures = [], []

    def fake_evaluate(pilot, *, trials, timing, seed, shield):
        k = len(runs)
        runs.append((timing, shield is not None, trials, seed))
        return dict(
            success_rate=0.5 + k / 100,
            collision_rate=0.25,
            limit_rate=0.125,
            timeout_rate=0.125 - k / 100,
            mean_speed=2.0 + k / 10,
        )

    def fake_pictures(pilot, *, seeds, out, timing):
        pictures.append(("flights", list(seeds), Path(out), timing))
        return [{"outcome": "goal"}] * 4

    def fake_fly(pilot, *, seed, out_dir, timing):
        pictures.append(("fly", seed, Path(out_dir), timing))

    monkeypatch.setattr(evaluation, "evaluate", fake_evaluate)
    monkeypatch.setattr(evaluation, "flights_picture", fake_pictures)
    monkeypatch.setattr(evaluation, "fly", fake_fly)
    argv = ["demo", "--rays", "200", "--repeats", "2", "--trials", "3", "--out", str(tmp_path)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert runs == [
        ("async", False, 3, 12345),
        ("ideal", False, 3, 12345),
        ("async", True, 3, 12345),
        ("ideal", True, 3, 12345),
    ]
    labels = ["async 10 Hz", "ideal 100 Hz", "async 10 Hz + safety shield"]
    labels.append("ideal 100 Hz + safety shield")
    for k, label in enumerate(labels):
        row = f"| {label} | {50 + k:.1f}% | 25.0% | 12.5% | {12.5 - k:.1f}% | {2 + k / 10:.2f} |"
        assert row in out, row
    assert pictures == [
        ("flights", [0, 1, 2, 3], tmp_path / "flights.png", "async"),
        ("fly", 3, tmp_path, "async"),
    ]


@pytest.mark.slow
def test_demo_prints_the_table_and_writes_the_flights(tmp_path, capsys):
    args = ["demo", "--trials", "2", "--repeats", "3", "--out", str(tmp_path)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "| async 10 Hz |" in out and "| ideal 100 Hz |" in out
    assert "| async 10 Hz + safety shield |" in out
    assert "| perception | success | collision | limit | timeout |" in out
    assert (tmp_path / "flights.png").stat().st_size > 0
    assert (tmp_path / "flight.gif").stat().st_size > 0


def test_version_and_help(capsys):
    import asyncnav

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == asyncnav.__version__
    assert main([]) == 2  # no command: the help, and a failing status
    top = capsys.readouterr().out
    assert top.startswith("usage: asyncnav")
    for command in ("demo", "fly", "eval", "train", "imitate", "refine"):
        assert command in top
    with pytest.raises(SystemExit) as exit_:
        main(["eval", "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    for option in (
        "--policy",
        "--trials",
        "--timing",
        "--speed",
        "--density",
        "--perception-hz",
        "--seed",
        "--json",
        "--shield",
    ):
        assert option in text, option
    assert "12345" in text  # the defaults are shown


@pytest.mark.parametrize(
    "argv, message",
    [
        (["eval", "--timing", "fast"], "invalid choice: 'fast'"),
        (["eval", "--trials", "many"], "invalid int value: 'many'"),
        (["demo", "--rays", "0"], "--rays, --repeats and --trials must be >= 1"),
        (["launch"], "invalid choice: 'launch'"),
        (["imitate"], "the following arguments are required: --out"),
    ],
)
def test_bad_arguments_exit_with_status_2_and_say_why(capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["eval", "--policy", "planner", "--trials", "0"], "trials must be >= 1, got 0"),
        (["train", "--envs", "0"], "num_envs >= 1"),
    ],
)
def test_bad_values_are_a_clear_error_with_status_2(tmp_path, capsys, argv, message):
    if argv[0] == "train":
        argv = [*argv, "--out", str(tmp_path / "run")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"asyncnav {argv[0]}: ") and message in err


def test_recipe_runs_imitation_then_refinement_and_resumes_after_the_first(
    tmp_path, capsys, monkeypatch
):
    """`asyncnav recipe NAME` chains the two stages of a model's recipe; a run stopped after
    the imitation picks up at the refinement."""
    from asyncnav import recipes
    from asyncnav.models.io import policy_provenance, policy_wall_time

    imitation = {
        "seed": 1,
        "num_envs": 4,
        "iterations": 1,
        "steps_per_iteration": 20,
        "keep_every": 2,
        "gradient_steps": 0,
        "final_gradient_steps": 5,
        "expert_decay": 1.0,
        "teacher": "kinodynamic",
        "timing": "async",
        "use_tem": False,
        "hidden_dims": [16],
        "torch_threads": 1,
    }
    (tmp_path / "no-tem.json").write_text(json.dumps(imitation))
    (tmp_path / "no-tem-refine.json").write_text(
        json.dumps(
            {"rounds": 1, "num_envs": 2, "steps": 20, "gradient_steps": 2, "ideal_rounds": 0}
        )
    )
    monkeypatch.setattr(recipes, "recipe_path", lambda name: tmp_path / f"{name}.json")
    import asyncnav.cli as cli

    monkeypatch.setattr(cli, "recipe_path", recipes.recipe_path)
    out, work = tmp_path / "model.pt", tmp_path / "work"
    assert main(["recipe", "no-tem", "--out", str(out), "--work-dir", str(work)]) == 0
    assert (work / "imitated.pt").is_file() and not load_policy(out).use_tem
    steps, recipe = policy_provenance(out)
    assert "kinodynamic teacher" in recipe and "then refined" in recipe
    assert steps == policy_provenance(work / "imitated.pt")[0] + 2 * 20
    # The wall time of each stage's sittings is kept in its work dir; the model's adds both.
    ledger = {
        s: json.loads((work / s / "wall_time.json").read_text())["seconds"]
        for s in ("imitate", "refine")
    }
    assert policy_wall_time(work / "imitated.pt") == pytest.approx(ledger["imitate"], abs=0.5)
    assert policy_wall_time(out) == pytest.approx(ledger["imitate"] + ledger["refine"], abs=0.5)
    # Stopped after the imitation: the refinement alone runs again, on the same student.
    out.unlink()
    imitated_before = (work / "imitated.pt").read_bytes()
    capsys.readouterr()
    assert main(["recipe", "no-tem", "--out", str(out), "--work-dir", str(work)]) == 0
    assert "final fit" not in capsys.readouterr().out  # no imitation this time
    assert (work / "imitated.pt").read_bytes() == imitated_before and out.is_file()
