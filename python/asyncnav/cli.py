"""The ``asyncnav`` command line."""

from __future__ import annotations

import argparse
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``asyncnav`` console script; returns the exit status."""
    parser = argparse.ArgumentParser(prog="asyncnav", description=__doc__)
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    commands = parser.add_subparsers(dest="command")
    demo = commands.add_parser("demo", help="pillarize a generated LiDAR frame and time it")
    demo.add_argument("--rays", type=int, default=20_000, help="rays in the frame (default 20000)")
    demo.add_argument("--repeats", type=int, default=200, help="timing repeats (default 200)")
    fly = commands.add_parser(
        "fly", help="fly one ForestNav episode with a scripted pilot; write flight.png/.gif"
    )
    fly.add_argument("--seed", type=int, default=0)
    fly.add_argument("--timing", choices=["ideal", "async", "sync"], default="async")
    fly.add_argument("--speed", type=float, default=2.5, help="desired speed, m/s")
    fly.add_argument("--density", type=float, default=0.2, help="prisms per m^2")
    fly.add_argument("--out", default=".", help="folder for flight.png and flight.gif")
    args = parser.parse_args(argv)

    if args.version:
        import asyncnav

        print(asyncnav.__version__)
        return 0
    if args.command == "demo":
        if args.rays < 1 or args.repeats < 1:
            parser.error("--rays and --repeats must be >= 1")
        from asyncnav.demo import main as demo_main

        demo_main(num_rays=args.rays, repeats=args.repeats)
        return 0
    if args.command == "fly":
        from asyncnav.flight_demo import fly as fly_episode

        result = fly_episode(
            seed=args.seed,
            out_dir=args.out,
            timing=args.timing,
            v_des=args.speed,
            density=args.density,
        )
        print(
            " ".join(
                f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in result.items()
            )
        )
        print(f"wrote {args.out}/flight.png and {args.out}/flight.gif")
        return 0
    parser.print_help()
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
