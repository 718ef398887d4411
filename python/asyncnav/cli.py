"""The ``asyncnav`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``asyncnav`` console script; returns the exit status."""
    parser = argparse.ArgumentParser(prog="asyncnav", description=__doc__)
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    commands = parser.add_subparsers(dest="command")
    demo = commands.add_parser(
        "demo",
        help="pillarize a LiDAR frame, evaluate the pretrained policy, picture a few flights",
    )
    demo.add_argument("--rays", type=int, default=20_000, help="rays in the frame (default 20000)")
    demo.add_argument("--repeats", type=int, default=200, help="timing repeats (default 200)")
    demo.add_argument("--trials", type=int, default=50, help="episodes per timing (default 50)")
    demo.add_argument("--out", default="asyncnav-demo", help="folder for flights.png / flight.gif")
    fly = commands.add_parser(
        "fly", help="fly one ForestNav episode with a pilot; write flight.png and flight.gif"
    )
    fly.add_argument(
        "--pilot",
        default="pretrained",
        help="'pretrained', 'gap' or 'planner' (scripted; the planner sees the true world), or a "
        "policy file",
    )
    fly.add_argument("--seed", type=int, default=0)
    fly.add_argument("--timing", choices=["ideal", "async", "sync"], default="async")
    fly.add_argument("--speed", type=float, default=2.5, help="desired speed, m/s")
    fly.add_argument("--density", type=float, default=0.2, help="prisms per m^2")
    fly.add_argument("--out", default=".", help="folder for flight.png and flight.gif")
    _add_shield_flag(fly)
    train = commands.add_parser("train", help="PPO with the two-stage curriculum (resumable)")
    train.add_argument("--config", help="JSON or TOML file of TrainConfig fields")
    train.add_argument("--out", help="run folder (checkpoint.pt, tb/ logs, config.json)")
    train.add_argument("--envs", type=int, help="parallel envs")
    train.add_argument("--stage1-steps", type=int, help="env steps of stage I (ideal timing)")
    train.add_argument("--stage2-steps", type=int, help="env steps of stage II (async timing)")
    train.add_argument("--seed", type=int)
    train.add_argument("--no-tem", action="store_true", help="the TEM ablation")
    train.add_argument("--resume", action="store_true", help="continue from --out/checkpoint.pt")
    train.add_argument("--max-updates", type=int, help="stop after this many PPO updates")
    im = commands.add_parser(
        "imitate",
        help="behaviour cloning (DAgger or DART) of a scripted teacher (the privileged planner)",
    )
    im.add_argument("--out", required=True, help="policy file to write (e.g. runs/bc/policy.pt)")
    im.add_argument("--config", help="JSON or TOML file of ImitationConfig fields")
    im.add_argument("--iterations", type=int)
    im.add_argument("--envs", type=int)
    im.add_argument("--seed", type=int)
    im.add_argument(
        "--workers",
        type=int,
        help="processes that fly the DART data, one core each and at most one per core at a "
        "time; each flies --envs envs of its own, so more workers fly more data",
    )
    im.add_argument(
        "--work-dir",
        help="keep the run's flown data and the final fit's checkpoints here, so that the same "
        "command resumes a stopped run; delete it once the policy is written (it holds the "
        "whole data set)",
    )
    rf = commands.add_parser(
        "refine",
        help="fine-tune a student on its own flights through a clearance barrier (DAgger "
        "without labels, asyncnav.training.refine)",
    )
    rf.add_argument(
        "--policy",
        default="pretrained",
        help="the student to refine: a policy file, checkpoint or 'pretrained'; it is also the "
        "anchor its KL term holds the refined copy to",
    )
    rf.add_argument("--out", required=True, help="policy file to write")
    rf.add_argument("--config", help="JSON or TOML file of RefineConfig fields")
    rf.add_argument("--rounds", type=int)
    rf.add_argument("--envs", type=int, help="envs flown per round")
    rf.add_argument("--steps", type=int, help="control steps flown per round")
    rf.add_argument("--gradient-steps", type=int, help="fine-tune steps per round")
    rf.add_argument("--seed", type=int)
    rf.add_argument(
        "--work-dir",
        help="keep each finished round's states and student here, so that the same command "
        "resumes a stopped run; delete it once the policy is written (about 0.5 GB a flight)",
    )
    ev = commands.add_parser("eval", help="success/collision/timeout rates of a policy")
    ev.add_argument(
        "--policy",
        default="pretrained",
        help="policy file, checkpoint, 'pretrained', or a scripted pilot: 'gap' (the gap "
        "follower) or 'planner' (the privileged planner)",
    )
    ev.add_argument("--trials", type=int, default=100)
    ev.add_argument("--density", type=float, default=0.2)
    ev.add_argument("--speed", type=float, default=2.5)
    ev.add_argument("--timing", choices=["async", "ideal", "sync"], default="async")
    ev.add_argument("--perception-hz", type=float, default=10.0)
    ev.add_argument("--seed", type=int, default=12345, help="evaluation worlds (not training's)")
    ev.add_argument("--json", help="also write the result to this file")
    _add_shield_flag(ev)
    args = parser.parse_args(argv)

    if args.version:
        import asyncnav

        print(asyncnav.__version__)
        return 0
    if args.command == "demo" and min(args.rays, args.repeats, args.trials) < 1:
        parser.error("--rays, --repeats and --trials must be >= 1")
    if args.command in ("train", "eval", "imitate", "refine", "demo", "fly"):
        from asyncnav.errors import AsyncnavError

        run = {
            "train": _train,
            "eval": _eval,
            "imitate": _imitate,
            "refine": _refine,
            "demo": _demo,
            "fly": _fly,
        }[args.command]
        try:
            return run(args)
        except (FileNotFoundError, AsyncnavError, ValueError) as e:
            print(f"asyncnav {args.command}: {e}", file=sys.stderr)
            return 2
    parser.print_help()
    return 2


def _add_shield_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--shield",
        action="store_true",
        help="pass every action through asyncnav.safety.SafetyShield, a filter on the policy's own "
        "pseudo-image and state (not part of the paper's system)",
    )


def _fly(args: argparse.Namespace) -> int:
    from asyncnav.flight_demo import fly, make_pilot

    pilot, name = make_pilot(args.pilot, shield=args.shield)
    print(f"flying one ForestNav episode ({args.timing} perception, {args.speed} m/s, {name})")
    result = fly(
        pilot,
        seed=args.seed,
        out_dir=args.out,
        timing=args.timing,
        v_des=args.speed,
        density=args.density,
    )
    result.pop("frame")
    print(
        " ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in result.items())
    )
    print(f"wrote {args.out}/flight.png and {args.out}/flight.gif")
    return 0


def _demo(args: argparse.Namespace) -> int:
    from pathlib import Path

    from asyncnav.demo import main as pillar_demo
    from asyncnav.flight_demo import PolicyPilot, flights_picture, fly
    from asyncnav.safety import SafetyShield
    from asyncnav.training.evaluate import evaluate
    from asyncnav.training.policy_io import load_policy

    pillar_demo(num_rays=args.rays, repeats=args.repeats)
    policy = load_policy("pretrained")
    print(
        f"\nthe pretrained policy on {args.trials} new forests per row "
        "(density 0.2 /m^2, 2.5 m/s, seed 12345; the paper's Table I setting):"
    )
    print(f"| perception | success | collision | limit | timeout | mean speed m/s |\n|{'---|' * 6}")
    rows = (
        ("async", "async 10 Hz", None),
        ("ideal", "ideal 100 Hz", None),
        ("async", "async 10 Hz + safety shield", SafetyShield()),
        ("ideal", "ideal 100 Hz + safety shield", SafetyShield()),
    )
    for timing, label, shield in rows:
        r = evaluate(policy, trials=args.trials, timing=timing, seed=12345, shield=shield)
        print(
            f"| {label} | {r['success_rate']:.1%} | {r['collision_rate']:.1%} | "
            f"{r['limit_rate']:.1%} | {r['timeout_rate']:.1%} | {r['mean_speed']:.2f} |"
        )
    print(
        f"({args.trials} worlds move these rates by several points; on 1000 worlds, and beside "
        "the paper's 91.08 / 93.67 %, see BENCHMARKS.md. The safety shield, asyncnav.safety, "
        "is not part of the paper's system: it filters the policy's actions on its own "
        "pseudo-image and state)"
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pilot = PolicyPilot(policy)
    flights = flights_picture(pilot, seeds=range(4), out=out / "flights.png", timing="async")
    outcomes = ", ".join(f["outcome"] for f in flights)
    print(f"\nwrote {out}/flights.png: four async flights ({outcomes})")
    fly(pilot, seed=3, out_dir=out, timing="async")
    print(f"wrote {out}/flight.gif and {out}/flight.png: one flight, frame by frame")
    return 0


def _config(cls, path: str | None, overrides: dict):
    """``cls``'s defaults, or its fields from the config file at ``path``, with the flags
    that were given (not None) in ``overrides`` replacing them."""
    import dataclasses

    from asyncnav.training.config_io import read_config_file

    cfg = cls.from_dict(read_config_file(path)) if path else cls()
    return dataclasses.replace(cfg, **{k: v for k, v in overrides.items() if v is not None})


def _train(args: argparse.Namespace) -> int:
    import dataclasses

    from asyncnav.training.trainer import TrainConfig, Trainer

    overrides = {
        "out_dir": args.out,
        "num_envs": args.envs,
        "stage1_env_steps": args.stage1_steps,
        "stage2_env_steps": args.stage2_steps,
        "seed": args.seed,
    }
    cfg = _config(TrainConfig, args.config, overrides)
    if args.no_tem:
        cfg = dataclasses.replace(cfg, use_tem=False)
    cfg.validate()
    trainer = Trainer(cfg, resume=args.resume)
    trainer.run(max_updates=args.max_updates)
    print(f"checkpoint: {trainer.checkpoint_path}")
    return 0


def _imitate(args: argparse.Namespace) -> int:
    import dataclasses
    import json
    from pathlib import Path

    from asyncnav.training.imitation import ImitationConfig, imitate
    from asyncnav.training.policy_io import save_policy

    overrides = {
        "iterations": args.iterations,
        "num_envs": args.envs,
        "seed": args.seed,
        "collect_workers": args.workers,
    }
    cfg = _config(ImitationConfig, args.config, overrides)
    policy, history = imitate(cfg, log=lambda line: print(line, flush=True), work_dir=args.work_dir)
    out = save_policy(
        policy,
        args.out,
        trained_env_steps=history[-1]["env_steps"],
        recipe=f"{cfg.method()} of the {cfg.teacher} teacher: "
        f"{json.dumps(dataclasses.asdict(cfg))}",
    )
    Path(out).with_suffix(".history.json").write_text(json.dumps(history, indent=1))
    print(f"policy: {out}")
    return 0


def _refine(args: argparse.Namespace) -> int:
    import dataclasses
    import json

    from asyncnav.training.policy_io import load_policy, policy_provenance, save_policy
    from asyncnav.training.refine import RefineConfig, refine

    overrides = {
        "rounds": args.rounds,
        "num_envs": args.envs,
        "steps": args.steps,
        "gradient_steps": args.gradient_steps,
        "seed": args.seed,
    }
    cfg = _config(RefineConfig, args.config, overrides)
    trained_steps, recipe = policy_provenance(args.policy)
    policy = refine(
        load_policy(args.policy),
        cfg,
        log=lambda line: print(line, flush=True),
        work_dir=args.work_dir,
    )
    settings = json.dumps(dataclasses.asdict(cfg))
    refined = f"refined on its own flights through a clearance barrier: {settings}"
    out = save_policy(
        policy,
        args.out,
        trained_env_steps=trained_steps + cfg.env_steps(),
        recipe=f"{recipe} | then {refined}" if recipe else refined,
    )
    print(f"policy: {out}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    import json

    from asyncnav.safety import SafetyShield
    from asyncnav.training.evaluate import evaluate
    from asyncnav.training.pilots import scripted_pilot
    from asyncnav.training.policy_io import load_policy

    scripted = scripted_pilot(args.policy)
    policy = scripted[0] if scripted else load_policy(args.policy)
    result = evaluate(
        policy,
        trials=args.trials,
        density=args.density,
        speed=args.speed,
        timing=args.timing,
        perception_hz=args.perception_hz,
        seed=args.seed,
        shield=SafetyShield() if args.shield else None,
    )
    print(json.dumps(result, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
