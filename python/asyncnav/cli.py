"""The ``asyncnav`` command line: demo, fly, eval, experiment, train, imitate, refine,
recipe, export, ros2 (run, sim) and replay."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from asyncnav.deploy import commands as deploy_commands
from asyncnav.recipes import FIG4_MODELS as RECIPES
from asyncnav.recipes import PPO_RECIPES, ppo_recipe_path, recipe_path

_POLICY_SOURCES = (
    "a shipped policy ('pretrained' = 'proposed', 'ideal', 'no-tem', 'sync': the paper's four "
    "models, where this build ships them), a policy file or a training checkpoint, or a scripted "
    "pilot: 'gap' (the gap follower), 'mapping' (the classical mapping planner, sees only the "
    "LiDAR frames), 'planner' (the privileged planner, sees the true world) or 'kinodynamic' "
    "(the privileged kinodynamic planner, the oracle: sees the true world and plans within the "
    "vehicle's limits)"
)


class _Help(argparse.HelpFormatter):
    """Help that shows an option's default where it has one (not for flags or None)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if not (default is None or default is False or default == argparse.SUPPRESS):
            text += " (default: %(default)s)"
        return text


#: The note of the commands whose options fall back to a config file's fields.
_CONFIG_NOTE = "An option not given takes its value from --config, else the config's default."


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="asyncnav", description=__doc__, formatter_class=_Help)
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_demo(commands)
    _add_fly(commands)
    _add_eval(commands)
    _add_experiment(commands)
    _add_train(commands)
    _add_imitate(commands)
    _add_refine(commands)
    _add_recipe(commands)
    deploy_commands.add_export(lambda name, help: _command(commands, name, help))
    deploy_commands.add_ros2(lambda name, help: _command(commands, name, help))
    return parser


def _command(commands, name: str, help: str, note: str = "") -> argparse.ArgumentParser:
    description = f"{help}. {note}" if note else help
    return commands.add_parser(name, help=help, description=description, formatter_class=_Help)


def _add_demo(commands) -> None:
    p = _command(
        commands,
        "demo",
        "pillarize a LiDAR frame, evaluate the pretrained policy, picture a few flights",
    )
    p.add_argument("--rays", type=int, default=20_000, help="rays in the generated LiDAR frame")
    p.add_argument("--repeats", type=int, default=200, help="repeats of the pillarize timing")
    p.add_argument("--trials", type=int, default=50, help="episodes per row of the table")
    p.add_argument("--out", default="asyncnav-demo", help="folder for flights.png and flight.gif")


def _nav_default(name: str) -> object:
    """The env's default of keyword ``name`` (:data:`asyncnav.spec.NAV_DEFAULTS`)."""
    from asyncnav.spec import NAV_DEFAULTS

    return NAV_DEFAULTS[name]


def _add_env_flags(p: argparse.ArgumentParser, timings: Sequence[str]) -> None:
    from asyncnav.spec import TABLE_I_SPEED

    p.add_argument(
        "--timing",
        choices=list(timings),
        default=timings[0],
        help="perception timing: 'async' (control every 10 ms on the latest, stale frame), "
        "'ideal' (a fresh frame every control step), 'sync' (one decision per frame, held)",
    )
    p.add_argument("--speed", type=float, default=TABLE_I_SPEED, help="desired speed, m/s")
    p.add_argument(
        "--density", type=float, default=_nav_default("density"), help="obstacles per m^2"
    )
    _add_lidar_flag(p)
    p.add_argument(
        "--trunk",
        choices=["prism", "cylinder"],
        default=_nav_default("trunk"),
        help="the forest's trunks: upright prisms (the paper's) or cylinders inscribed in them",
    )
    p.add_argument(
        "--dynamic-obstacles",
        type=int,
        default=_nav_default("dynamic_obstacles"),
        metavar="N",
        help="walkers (upright capsules) crossing the route in each episode, timed to meet the "
        "vehicle; their speed is the env's dynamic_speed",
    )
    p.add_argument(
        "--vehicle-body",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="collide as a box of these full sides (m: arms and guards) at the vehicle's "
        "attitude instead of the sphere of the env's vehicle_radius",
    )
    p.add_argument(
        "--world",
        metavar="FILE",
        help="fly this world file (TOML or JSON: start, goal, obstacles; see "
        "asyncnav.worlds), or a shipped world by name (indoor-dynamic: the paper's Fig. 5(b)), "
        "in every episode instead of drawn forests (--density and --trunk are then unused)",
    )


def _world_flags(args: argparse.Namespace) -> dict:
    """The env keywords of --trunk, --dynamic-obstacles, --vehicle-body and --world; the world
    file is read here first, so that a bad one is reported before any pilot is loaded."""
    walkers = {"dynamic_obstacles": args.dynamic_obstacles}
    if args.vehicle_body is not None:
        walkers["vehicle_body"] = tuple(args.vehicle_body)
    if args.world is None:
        return {"trunk": args.trunk, **walkers}
    from asyncnav.worlds import load_world

    path = load_world(args.world).path  # a shipped world's name resolves to its file
    return {"world": str(Path(path).resolve()), **walkers}


def _add_lidar_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--lidar",
        choices=["grid", "mid360"],
        default=_nav_default("lidar"),
        help="the LiDAR: 'grid' (one ray through each pillar's centre) or 'mid360' (the Livox "
        "Mid-360-like non-repetitive pattern)",
    )


def _add_scale_flags(p: argparse.ArgumentParser) -> None:
    """--workers, --num-envs, --ray and --quiet of the commands that fly many trials."""
    p.add_argument(
        "--workers",
        type=int,
        help="processes that fly the trials, one core each (default: one per available core "
        "when there are enough trials to pay for starting them, else 1); with --ray, the "
        "number of Ray tasks (default: one per CPU of the cluster)",
    )
    p.add_argument(
        "--num-envs",
        type=int,
        help="envs flown at once, over all workers (default: 256 or the trials, if fewer); "
        "results do not depend on it beyond float rounding",
    )
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="fly on the Ray cluster at ADDRESS ('auto': the cluster this machine is in; "
        "'local': start one here); needs the ray extra",
    )
    p.add_argument(
        "--quiet", action="store_true", help="no progress bar (none is shown off a terminal)"
    )


def _add_shield_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--shield",
        action="store_true",
        help="pass every action through asyncnav.safety.SafetyShield, a filter on the policy's "
        "own pseudo-image and state (not part of the paper's system)",
    )


def _add_fly(commands) -> None:
    p = _command(
        commands, "fly", "fly one ForestNav episode with a pilot; write flight.png and flight.gif"
    )
    p.add_argument(
        "--policy",
        "--pilot",
        dest="pilot",
        default="pretrained",
        help=f"who flies (the same choice as eval's --policy): {_POLICY_SOURCES}",
    )
    p.add_argument("--seed", type=int, default=0, help="world and episode seed")
    _add_env_flags(p, ("async", "ideal", "sync"))
    p.add_argument("--out", default=".", help="folder for flight.png and flight.gif")
    _add_shield_flag(p)


def _add_eval(commands) -> None:
    from asyncnav.spec import POINT_ACTIONS

    p = _command(commands, "eval", "success/collision/limit/timeout rates of a policy")
    p.add_argument("--policy", default="pretrained", help=f"who flies: {_POLICY_SOURCES}")
    p.add_argument("--trials", type=int, default=100, help="episodes (worlds) flown")
    _add_env_flags(p, ("async", "ideal", "sync"))
    p.add_argument(
        "--perception-hz",
        type=float,
        default=_nav_default("perception_hz"),
        help="perception rate, Hz",
    )
    p.add_argument("--seed", type=int, default=12345, help="evaluation worlds (not training's)")
    p.add_argument("--json", help="also write the result to this file (checked before flying)")
    p.add_argument(
        "--fixed-aoi",
        type=float,
        metavar="SECONDS",
        help="feed a learned policy's TEM this age instead of the frame's: measures what the "
        "trained policy reads from its TEM (a diagnostic, not the paper's system)",
    )
    p.add_argument(
        "--action",
        choices=POINT_ACTIONS,
        help="the point action a learned policy flies: its Beta's mode (what imitation fits) "
        "or mean (nearer what a PPO policy's samples were trained to do); default: the one "
        "its file records (the mean for a training checkpoint or a file exported from one)",
    )
    _add_shield_flag(p)
    _add_scale_flags(p)


def _add_experiment(commands) -> None:
    p = _command(
        commands,
        "experiment",
        "the paper's Table I and Fig. 4 sweeps: CSV, JSON, markdown, plots, significance tests",
        "Cells already in --out with the same provenance are not flown again, so a stopped "
        "run resumes with the same command.",
    )
    p.add_argument(
        "name",
        choices=["table1", "fig4-speed", "fig4-density", "all"],
        help="table1: 0.2 /m^2, 2.5 m/s, 100 Hz vs 10 Hz perception; fig4-speed: 1-4 m/s at "
        "0.25 /m^2; fig4-density: 0.1-0.3 /m^2 at 4 m/s; all: the three",
    )
    p.add_argument("--trials", type=int, default=1000, help="worlds per cell")
    p.add_argument("--out", default="experiments", help="folder of the results and cache")
    p.add_argument(
        "--report-only",
        action="store_true",
        help="fly nothing: rewrite the reports from the cells in --out as they stand, whatever "
        "build flew them (each cell's provenance says which)",
    )
    p.add_argument(
        "--seed", type=int, default=12345, help="the worlds (a seed no training or tuning used)"
    )
    p.add_argument(
        "--model",
        action="append",
        dest="models",
        metavar="[LABEL=]SOURCE[@TIMING]",
        help=f"a model to fly, repeatable (default: the shipped models and the baselines). "
        f"SOURCE: {_POLICY_SOURCES}; TIMING: async (default), sync (one decision per frame) "
        "or ideal (flies with ideal perception in Fig. 4)",
    )
    _add_lidar_flag(p)
    _add_scale_flags(p)


def _add_train(commands) -> None:
    p = _command(
        commands,
        "train",
        "PPO with the two-stage curriculum (resumable; data-parallel under torchrun: "
        "torchrun --nproc-per-node K -m asyncnav train ...)",
        _CONFIG_NOTE,
    )
    source = p.add_mutually_exclusive_group()
    source.add_argument("--config", help="JSON or TOML file of TrainConfig fields")
    source.add_argument(
        "--recipe",
        choices=PPO_RECIPES,
        help="a shipped PPO recipe: ppo-scratch (the paper's method from random weights) or "
        "ppo-finetune (PPO on the shipped imitation policy)",
    )
    p.add_argument("--out", help="run folder (checkpoint.pt, tb/ logs, config.json)")
    p.add_argument("--envs", type=int, help="parallel envs")
    p.add_argument("--stage1-steps", type=int, help="env steps of the first curriculum stage")
    p.add_argument("--stage2-steps", type=int, help="env steps of the second curriculum stage")
    p.add_argument("--seed", type=int, help="seed of the run (envs, weights, sampling)")
    p.add_argument("--no-tem", action="store_true", help="the TEM ablation: no AoI input")
    p.add_argument("--resume", action="store_true", help="continue from --out/checkpoint.pt")
    p.add_argument("--max-updates", type=int, help="stop after this many PPO updates")
    p.add_argument(
        "--device", help="the learner's device: cpu, cuda[:K] or auto (the simulator stays on CPU)"
    )
    p.add_argument("--torch-threads", type=int, help="the learner's threads (default: the cores)")
    p.add_argument("--sim-threads", type=int, help="the simulator's threads (default: the cores)")


def _add_imitate(commands) -> None:
    p = _command(
        commands,
        "imitate",
        "behaviour cloning (DAgger or DART) of a scripted teacher (the privileged planner)",
        _CONFIG_NOTE,
    )
    p.add_argument("--out", required=True, help="policy file to write (e.g. runs/bc/policy.pt)")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--config", help="JSON or TOML file of ImitationConfig fields")
    source.add_argument(
        "--recipe",
        choices=RECIPES,
        help="a shipped recipe: one of the paper's four models (Fig. 4), as the shipped policy "
        "of that name was made",
    )
    p.add_argument("--iterations", type=int, help="collection and fit rounds")
    p.add_argument("--envs", type=int, help="envs flown per worker")
    p.add_argument("--seed", type=int, help="seed of the run (worlds, noise, weights)")
    p.add_argument(
        "--workers",
        type=int,
        help="processes that fly the DART data, one core each and at most one per core at a "
        "time; each flies --envs envs of its own, so more workers fly more data",
    )
    p.add_argument(
        "--work-dir",
        help="keep the run's flown data and the final fit's checkpoints here, so that the same "
        "command resumes a stopped run; delete it once the policy is written (it holds the "
        "whole data set)",
    )
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="fly the workers' data as tasks on the Ray cluster at ADDRESS ('auto' or "
        "'local'); --work-dir must then be a folder every node sees",
    )


def _add_refine(commands) -> None:
    p = _command(
        commands,
        "refine",
        "fine-tune a student on its own flights through a clearance barrier (DAgger without "
        "labels, asyncnav.learning.refine)",
        _CONFIG_NOTE,
    )
    p.add_argument(
        "--policy",
        default="pretrained",
        help="the student to refine: a policy file, checkpoint or 'pretrained'; it is also the "
        "anchor its KL term holds the refined copy to",
    )
    p.add_argument("--out", required=True, help="policy file to write")
    p.add_argument("--config", help="JSON or TOML file of RefineConfig fields")
    p.add_argument("--rounds", type=int, help="rounds of flying and fine-tuning")
    p.add_argument("--envs", type=int, help="envs flown per round")
    p.add_argument("--steps", type=int, help="control steps flown per round")
    p.add_argument("--gradient-steps", type=int, help="fine-tune steps per round")
    p.add_argument("--seed", type=int, help="seed of the run (worlds)")
    p.add_argument(
        "--work-dir",
        help="keep each finished round's states and student here, so that the same command "
        "resumes a stopped run; delete it once the policy is written (about 0.5 GB a flight)",
    )


def _add_recipe(commands) -> None:
    p = _command(
        commands,
        "recipe",
        "train one of the paper's four models by its whole shipped recipe: imitation, then "
        "refinement (resumable)",
    )
    p.add_argument("name", choices=list(RECIPES), help="the model whose recipe to run")
    p.add_argument("--out", required=True, help="policy file to write")
    p.add_argument(
        "--work-dir",
        required=True,
        help="both stages' work (imitate/, imitated.pt, refine/): the same command resumes a "
        "stopped run where it stopped; delete it once the policy is written (about 16 GB)",
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``asyncnav`` console script; returns the exit status."""
    parser = _parser()
    argv, ros_args = deploy_commands.split_ros_args(list(sys.argv[1:] if argv is None else argv))
    args = parser.parse_args(argv)
    args.ros_args = ros_args
    if args.version:
        import asyncnav

        print(asyncnav.__version__)
        return 0
    if args.command == "demo" and min(args.rays, args.repeats, args.trials) < 1:
        parser.error("--rays, --repeats and --trials must be >= 1")
    run = {
        "train": _train,
        "eval": _eval,
        "experiment": _experiment,
        "imitate": _imitate,
        "refine": _refine,
        "recipe": _recipe,
        "demo": _demo,
        "fly": _fly,
        **deploy_commands.COMMANDS,
    }.get(args.command)
    if run is None:
        parser.print_help()
        return 2
    import warnings

    from asyncnav.errors import AsyncnavError

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        print(f"asyncnav {args.command}: warning: {message}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.showwarning = show
        try:
            return run(args)
        except (FileNotFoundError, AsyncnavError, ValueError, ImportError) as e:
            print(f"asyncnav {args.command}: {e}", file=sys.stderr)
            return 2


def _fly(args: argparse.Namespace) -> int:
    from asyncnav.evaluation.flights import fly
    from asyncnav.pilots import make_pilot, pilot_description
    from asyncnav.threads import thread_counts

    _writable_folder(args.out, "--out")
    world = _world_flags(args)
    pilot = make_pilot(args.pilot, shield=args.shield)
    _warn_outside_training(args.pilot, args.density, args.speed)
    name = pilot_description(args.pilot, shield=args.shield)
    print(f"flying one ForestNav episode ({args.timing} perception, {args.speed} m/s, {name})")
    with thread_counts(torch_threads=1):
        result = fly(
            pilot,
            seed=args.seed,
            out_dir=args.out,
            timing=args.timing,
            v_des=args.speed,
            density=args.density,
            lidar=args.lidar,
            **world,
        )
    result.pop("frame")
    print(
        " ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in result.items())
    )
    print(f"wrote {args.out}/flight.png and {args.out}/flight.gif")
    return 0


def _demo(args: argparse.Namespace) -> int:
    from asyncnav.demo import tour

    _writable_folder(args.out, "--out")
    tour(num_rays=args.rays, repeats=args.repeats, trials=args.trials, out=args.out)
    return 0


def _config(cls, path: str | None, overrides: dict):
    """``cls``'s defaults, or its fields from the config file at ``path``, with the flags
    that were given (not None) in ``overrides`` replacing them."""
    import dataclasses

    from asyncnav.learning.config_files import read_config_file

    cfg = cls.from_dict(read_config_file(path)) if path else cls()
    return dataclasses.replace(cfg, **{k: v for k, v in overrides.items() if v is not None})


def _train(args: argparse.Namespace) -> int:
    import dataclasses

    from asyncnav.learning.trainer import TrainConfig, Trainer, require_tensorboard

    try:
        require_tensorboard("asyncnav train")
    except ImportError as e:
        print(e, file=sys.stderr)
        return 2
    overrides = {
        "out_dir": args.out,
        "num_envs": args.envs,
        "seed": args.seed,
        "device": args.device,
        "torch_threads": args.torch_threads,
        "sim_threads": args.sim_threads,
    }
    path = args.config or (args.recipe and str(ppo_recipe_path(args.recipe)))
    cfg = _config(TrainConfig, path, overrides)
    cfg = cfg.with_budgets(args.stage1_steps, args.stage2_steps)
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

    from asyncnav.learning.config_files import training_env
    from asyncnav.learning.imitation import ImitationConfig, imitate
    from asyncnav.learning.work_dir import SittingClock
    from asyncnav.models.io import save_policy

    overrides = {
        "iterations": args.iterations,
        "num_envs": args.envs,
        "seed": args.seed,
        "collect_workers": args.workers,
    }
    path = args.config or (args.recipe and str(recipe_path(args.recipe)))
    cfg = _config(ImitationConfig, path, overrides)
    clock = SittingClock(args.work_dir)
    policy, history = imitate(cfg, log=_saving(clock), work_dir=args.work_dir, ray_address=args.ray)
    out = save_policy(
        policy,
        args.out,
        trained_env_steps=history[-1]["env_steps"],
        recipe=f"{cfg.method()} of the {cfg.teacher} teacher: "
        f"{json.dumps(dataclasses.asdict(cfg))}",
        env={**training_env(cfg.env), "timing": cfg.timing},
        wall_time_s=clock.total(),
    )
    clock.save()
    Path(out).with_suffix(".history.json").write_text(json.dumps(history, indent=1))
    print(f"policy: {out}")
    return 0


def _refine(args: argparse.Namespace) -> int:
    import dataclasses
    import json

    from asyncnav.learning.config_files import training_env
    from asyncnav.learning.refine import RefineConfig, refine
    from asyncnav.learning.work_dir import SittingClock
    from asyncnav.models.io import load_policy, policy_provenance, policy_wall_time, save_policy

    overrides = {
        "rounds": args.rounds,
        "num_envs": args.envs,
        "steps": args.steps,
        "gradient_steps": args.gradient_steps,
        "seed": args.seed,
    }
    cfg = _config(RefineConfig, args.config, overrides)
    trained_steps, recipe = policy_provenance(args.policy)
    clock = SittingClock(args.work_dir)
    policy = refine(load_policy(args.policy), cfg, log=_saving(clock), work_dir=args.work_dir)
    settings = json.dumps(dataclasses.asdict(cfg))
    refined = f"refined on its own flights through a clearance barrier: {settings}"
    out = save_policy(
        policy,
        args.out,
        trained_env_steps=trained_steps + cfg.env_steps(),
        recipe=f"{recipe} | then {refined}" if recipe else refined,
        env={**training_env(cfg.env), "timing": cfg.timing, "v_des": cfg.v_des},
        wall_time_s=_after(policy_wall_time(args.policy), clock.total()),
    )
    clock.save()
    print(f"policy: {out}")
    return 0


def _saving(clock):
    """A log callback that prints each line and records the run's wall time so far in its
    work dir (:class:`~asyncnav.learning.work_dir.SittingClock`): a stopped sitting's time
    counts up to its last line."""

    def log(line: str) -> None:
        print(line, flush=True)
        clock.save()

    return log


def _after(earlier_s: float | None, this_s: float) -> float | None:
    """The wall time of a training stage after another (None where the earlier one's is not
    recorded: the sum would understate it)."""
    return None if earlier_s is None else earlier_s + this_s


def _recipe(args: argparse.Namespace) -> int:
    from asyncnav.recipes import refine_recipe_path

    _writable_file(args.out, "--out")
    work = Path(args.work_dir)
    imitated = work / "imitated.pt"
    if not imitated.is_file():  # written whole at the end of its stage: its presence is done
        stage = ["imitate", "--recipe", args.name, "--out", str(imitated)]
        status = main([*stage, "--work-dir", str(work / "imitate")])
        if status != 0:
            return status
    refine = ["refine", "--policy", str(imitated), "--out", args.out]
    refine += ["--config", str(refine_recipe_path(args.name)), "--work-dir", str(work / "refine")]
    return main(refine)


def _writable_file(path: str | None, flag: str) -> None:
    """Refuse an output file that cannot be written, before any flying."""
    import os
    from pathlib import Path

    if path is None:
        return
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise ValueError(f"{flag} {path} is a folder; give a file name")
    if not folder.is_dir():
        raise ValueError(f"{flag} {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or (target.exists() and not os.access(target, os.W_OK)):
        raise ValueError(f"{flag} {path} cannot be written")


def _writable_folder(path: str, flag: str) -> None:
    """Make an output folder now (refusing one that cannot be made or written), before any
    flying."""
    import os
    from pathlib import Path

    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"{flag} {path} cannot be made: {e.strerror}") from e
    if not os.access(folder, os.W_OK):
        raise ValueError(f"{flag} {path} cannot be written")


def _scale(args: argparse.Namespace, trials: int) -> dict:
    """The evaluation keywords of --workers, --num-envs, --ray and --quiet."""
    from asyncnav.threads import available_cores

    for flag, value in (("--workers", args.workers), ("--num-envs", args.num_envs)):
        if value is not None and value < 1:
            raise ValueError(f"{flag} must be >= 1, got {value}")
    workers = args.workers
    if workers is None and args.ray is not None:
        from asyncnav.workers import ray_cpus

        workers = min(trials, ray_cpus(args.ray))  # a task per CPU of the cluster
    elif workers is None:
        # Starting a worker costs seconds (importing torch): worth it from a few hundred trials.
        workers = available_cores() if trials >= 200 else 1
    return {
        "workers": workers,
        "num_envs": args.num_envs,
        "ray_address": args.ray,
        "progress": False if args.quiet else None,
    }


def _warn_outside_training(source: str, density: float, speed: float) -> None:
    """Warn when a learned policy flies outside the densities and speeds it was trained on."""
    from asyncnav.models.io import check_envelope
    from asyncnav.pilots import SCRIPTED

    if source not in SCRIPTED:
        check_envelope(source, density=density, speed=speed)


def _eval_run_record(args: argparse.Namespace) -> dict:
    """What an ``eval`` result needs to be traced to its worlds and policy: the policy named,
    its file's SHA-256 (None for a scripted pilot), the seed, density and desired speed."""
    from asyncnav.experiments.cells import policy_checksum

    return {
        "policy": args.policy,
        "policy_sha256": policy_checksum(args.policy),
        "seed": args.seed,
        "density": args.density,
        "speed": args.speed,
    }


def _eval(args: argparse.Namespace) -> int:
    import json

    from asyncnav.evaluation.evaluate import evaluate
    from asyncnav.pilots import make_pilot
    from asyncnav.spec import NAV_DEFAULTS
    from asyncnav.threads import thread_counts

    if args.trials < 1:
        raise ValueError(f"--trials must be >= 1, got {args.trials}")
    _writable_file(args.json, "--json")
    scale = _scale(args, args.trials)
    world = _world_flags(args)
    pilot = make_pilot(
        args.policy, shield=args.shield, fixed_aoi=args.fixed_aoi, point_action=args.action
    )
    _warn_outside_training(args.policy, args.density, args.speed)
    with thread_counts(torch_threads=1):
        result = evaluate(
            pilot,
            trials=args.trials,
            density=args.density,
            speed=args.speed,
            timing=args.timing,
            perception_hz=args.perception_hz,
            seed=args.seed,
            lidar=args.lidar,
            **world,
            **scale,
        )
    if args.fixed_aoi is not None:
        result["fixed_aoi_s"] = args.fixed_aoi
    flown_by = getattr(getattr(pilot, "pilot", pilot), "point_action", None)
    if flown_by not in (None, "mode"):
        result["action"] = flown_by
    result.update({k: v for k, v in world.items() if v != NAV_DEFAULTS.get(k)})
    result["run"] = _eval_run_record(args)
    print(json.dumps(result, indent=2))
    if args.json:
        from asyncnav.experiments.cells import write_json

        write_json(Path(args.json), result)
    return 0


def _experiment(args: argparse.Namespace) -> int:
    from asyncnav.experiments import CellRun, parse_model, run_experiments
    from asyncnav.threads import thread_counts

    if args.trials < 1:
        raise ValueError(f"--trials must be >= 1, got {args.trials}")
    _writable_folder(args.out, "--out")
    models = [parse_model(m) for m in args.models] if args.models else None
    scale = _scale(args, args.trials)
    run = CellRun(
        trials=args.trials,
        seed=args.seed,
        lidar=args.lidar,
        workers=scale["workers"],
        num_envs=scale["num_envs"],
        ray_address=scale["ray_address"],
    )
    with thread_counts(torch_threads=1):
        written = run_experiments(
            args.name,
            run,
            args.out,
            models,
            progress=scale["progress"],
            report_only=args.report_only,
        )
    for name, paths in written.items():
        print(f"{name}: " + ", ".join(str(p) for p in paths.values()))
    print(f"summary: {Path(args.out) / 'summary.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
