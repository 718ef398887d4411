"""The asyncnav command line, end to end on tiny budgets."""

import json

import pytest

from asyncnav.cli import main
from asyncnav.training.policy_io import load_policy


def test_fly_writes_the_pictures(tmp_path, capsys):
    assert main(["fly", "--seed", "3", "--out", str(tmp_path), "--density", "0.1"]) == 0
    assert (tmp_path / "flight.png").stat().st_size > 0
    assert (tmp_path / "flight.gif").stat().st_size > 0
    assert "outcome=" in capsys.readouterr().out


def test_train_then_eval_writes_the_issues_json(tmp_path):
    run = tmp_path / "run"
    args = [
        "train",
        "--out",
        str(run),
        "--envs",
        "2",
        "--stage1-steps",
        "64",
        "--stage2-steps",
        "64",
    ]
    assert main(args) == 0
    assert (run / "checkpoint.pt").is_file() and (run / "config.json").is_file()
    assert main(args + ["--resume"]) == 0  # nothing left to train: returns at once
    out = tmp_path / "result.json"
    code = main(
        [
            "eval",
            "--policy",
            str(run / "checkpoint.pt"),
            "--trials",
            "4",
            "--density",
            "0.2",
            "--speed",
            "2.5",
            "--timing",
            "async",
            "--perception-hz",
            "10",
            "--seed",
            "3",
            "--json",
            str(out),
        ]
    )
    assert code == 0
    result = json.loads(out.read_text())
    for key in ("success_rate", "collision_rate", "timeout_rate", "mean_speed", "trials"):
        assert key in result
    assert result["trials"] == 4


def test_refine_writes_a_policy_that_records_its_recipe(tmp_path, capsys):
    from asyncnav.training.policy_io import policy_provenance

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


def test_the_pretrained_policy_ships_and_flies(tmp_path, capsys):
    policy = load_policy("pretrained")
    assert policy.use_tem and not policy.training
    assert main(["eval", "--policy", "pretrained", "--trials", "2", "--density", "0.1"]) == 0
    assert '"trials": 2' in capsys.readouterr().out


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


def test_eval_the_planner_writes_the_issue_keys(tmp_path):
    out = tmp_path / "planner.json"
    args = ["eval", "--policy", "planner", "--trials", "4", "--seed", "3", "--json", str(out)]
    assert main(args) == 0
    result = json.loads(out.read_text())
    assert result["trials"] == 4
    assert result["success_rate"] + result["collision_rate"] + result["timeout_rate"] <= 1.0


def test_eval_with_the_shield_reports_how_often_it_stepped_in(tmp_path, capsys):
    out = tmp_path / "shielded.json"
    args = ["eval", "--shield", "--trials", "8", "--seed", "777", "--json", str(out)]
    assert main(args) == 0
    result = json.loads(out.read_text())
    assert result["trials"] == 8 and 0.0 < result["shield_rate"] < 0.5
    assert main(["fly", "--shield", "--seed", "3", "--out", str(tmp_path)]) == 0
    assert "with the safety shield" in capsys.readouterr().out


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
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip()
    assert main([]) == 2
