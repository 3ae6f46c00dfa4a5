"""`upes-twin run`: one scenario, its metrics table, and Rerun's ways to record or stream it."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from upes_twin.cli.common import check_writable, json_out
from upes_twin.errors import ConfigError


def cmd_run(args: argparse.Namespace) -> int:
    from upes_twin.experiments.report import metrics_table
    from upes_twin.params import load_params
    from upes_twin.sim.scenario import load_scenario, scenario_params
    from upes_twin.sim.simulation import run

    scn, path = load_scenario(args.scenario)
    if args.duration is not None:
        if not args.duration > 0:
            raise ConfigError(f"--duration: must be > 0 s (got {args.duration})")
        scn = scn.model_copy(update={"duration_s": args.duration})
    params = load_params(args.params) if args.params else scenario_params(scn, path)
    check_writable(args.json, args.save)
    print(f"{scn.name}: {scn.description}", flush=True)
    live = _live_stream(args, [j.name for j in scn.joint])
    kwargs = {
        "params": params,
        "seed": args.seed,
        "controller": args.controller,
        "progress": _progress_printer(scn.duration_s) if args.progress else None,
    }
    if live:
        kwargs.update(on_chunk=live.send, chunk_s=LIVE_CHUNK_S)
    if args.save:
        from upes_twin.viewer.recording import run_recorded

        # Recorded as it runs; the file replaces --save only once complete.
        res = run_recorded(scn, path, Path(args.save), **kwargs)
    else:
        res = run(scn, path, **kwargs)
    paper = scn.paper if scn.paper.get("table") in ("table4", "table6") else None
    print(metrics_table(res.metrics, paper))
    if live:
        live.finish(res, args)
    if args.save:
        print(f"wrote {args.save}")
    json_out(
        args.json,
        {
            "scenario": scn.name,
            "seed": args.seed if args.seed is not None else scn.seed,
            "controllers": res.controllers,
            "metrics": res.metrics,
        },
    )
    return 0


#: Simulated seconds per chunk when streaming live (each chunk costs Rerun about 10 ms).
LIVE_CHUNK_S = 0.5


class _LiveStream:
    """Streams a run to a viewer (--connect, --serve, --stdout, or a spawned viewer) as it runs."""

    def __init__(self, args: argparse.Namespace, driven: list[str]) -> None:
        import rerun as rr

        from upes_twin.viewer import recording

        self._recording = recording
        rr.script_setup(args, "upes_twin", default_blueprint=recording.blueprint(driven))
        self.rec = rr.get_global_data_recording()
        self._scene = None
        self._started = False

    def send(self, result: Any, k0: int, k1: int) -> None:
        """Send samples k0..k1-1 (the first call also sends the static parts)."""
        if not self._started:
            self._scene = self._recording.log_static(result, self.rec)
            self._started = True
        self._recording.log_chunk(result, self.rec, k0, k1, scene=self._scene)

    def finish(self, result: Any, args: argparse.Namespace) -> None:
        """Send the info documents again, now with the metrics, and close the stream."""
        import rerun as rr

        self._recording.log_info(result, self.rec)
        rr.script_teardown(args)


def _live_stream(args: argparse.Namespace, driven: list[str]) -> _LiveStream | None:
    """A live stream if the Rerun flags ask for one; None for --save alone or --headless."""
    if args.connect or args.serve or args.stdout:
        return _LiveStream(args, driven)
    if args.save or args.headless:
        return None
    if not os.environ.get("DISPLAY"):
        print("no display: not spawning a viewer (use --save FILE.rrd to record the run)")
        return None
    return _LiveStream(args, driven)


def _progress_printer(duration: float):
    def show(t: float) -> None:
        sys.stderr.write(f"\r  t = {t:5.1f} / {duration:.1f} s")
        if t + 1.0 > duration:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def add_rerun_args(parser: argparse.ArgumentParser) -> None:
    """Rerun's script flags, as ``rr.script_add_args`` (rerun-sdk 0.41) adds them, without
    importing rerun (0.4 s) in every command; a test checks that the two sets match."""
    parser.add_argument("--headless", action="store_true", help="Don't show GUI")
    parser.add_argument(
        "--connect", dest="connect", action="store_true", help="Connect to an external viewer"
    )
    parser.add_argument(
        "--serve",
        dest="serve",
        action="store_true",
        help="Host a GRPC & web server and open a web viewer connecting to it.",
    )
    parser.add_argument("--url", type=str, default=None, help="Connect to this Rerun URL")
    parser.add_argument(
        "--save", type=str, default=None, help="Save data to a .rrd file at this path"
    )
    parser.add_argument(
        "--stdout",
        dest="stdout",
        action="store_true",
        help="Log data to standard output, to be piped into a Rerun Viewer",
    )


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register run, with Rerun's own flags (--save, --connect, --serve, --stdout, --headless)."""
    p = sub.add_parser("run", help="run one scenario and print its metrics")
    p.add_argument("scenario", help="bundled scenario name or path to a .toml file")
    p.add_argument("--controller", help="use this controller on every driven joint")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--params", help="parameter file (TOML) instead of the scenario's")
    p.add_argument("--duration", type=float, help="override the duration [s]")
    p.add_argument("--json", help="write the metrics to this JSON file")
    p.add_argument("--progress", action="store_true", help="print simulated time as it runs")
    add_rerun_args(p)
    p.set_defaults(func=cmd_run)
