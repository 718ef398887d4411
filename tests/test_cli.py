"""The asyncnav command line, end to end on tiny budgets."""

import json

from asyncnav.cli import main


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


def test_missing_pretrained_policy_is_a_clear_error(capsys):
    assert main(["eval", "--policy", "pretrained", "--trials", "2"]) == 2
    assert "no pretrained policy" in capsys.readouterr().err


def test_version_and_help(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip()
    assert main([]) == 2
