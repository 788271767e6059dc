"""The ``flexcapture`` command: one entry point, a subcommand per job, ``--help`` on each."""
from __future__ import annotations

import argparse
import sys

from agents import baseline_cmd, compare, evaluate, report, simulate_cmd, sweep, train


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="flexcapture", description="Flexible free-floating space robot capture.")
    sub = parser.add_subparsers(dest="command", required=True)
    baseline_cmd.add_parser(sub)
    simulate_cmd.add_parser(sub)
    train.add_parser(sub)
    evaluate.add_parser(sub)
    compare.add_parser(sub)
    sweep.add_parser(sub)
    report.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:  # ConfigError is a ValueError
        print(f"flexcapture {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
