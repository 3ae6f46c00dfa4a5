"""Support for the scenario scripts in scenarios/: Rerun-example style argparse front ends."""

from __future__ import annotations

import argparse
import os
import sys

from upes_twin.cli.run import add_rerun_args, cmd_run
from upes_twin.errors import ConfigError


def parser(description: str) -> argparse.ArgumentParser:
    """An argparse parser with the run options and Rerun's own script flags."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--controller", help="use this controller on every driven joint")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--params", help="parameter file (TOML)")
    p.add_argument("--duration", type=float, help="override the duration [s]")
    p.add_argument("--json", help="write the metrics to this JSON file")
    add_rerun_args(p)
    return p


def run_script(scenario: str, args: argparse.Namespace) -> int:
    """Run a bundled scenario as `upes-twin run` does, with the script's parsed arguments."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    args.scenario = scenario
    args.progress = True
    try:
        return cmd_run(args)
    except ConfigError as err:
        sys.stderr.write(f"error: {err}\n")
        return 2
