"""The `upes-twin` command: list, run, reproduce, batch, bench, params, describe, replay.

Exit codes: 0 success, 2 bad input (one line on stderr naming what is wrong, no traceback),
130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from pathlib import Path
from typing import Any, NoReturn

from upes_twin.errors import ConfigError


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        raise SystemExit(2)


def _json_out(path: str | None, data: Any) -> None:
    if path:
        from upes_twin.files import atomic_write

        atomic_write(Path(path), json.dumps(data, indent=2) + "\n")
        print(f"wrote {path}")


def _check_writable(*paths: str | None) -> None:
    """Fail before any run if an output path cannot be written (a directory, no parent...)."""
    for p in paths:
        if not p:
            continue
        path = Path(p)
        if path.is_dir():
            raise ConfigError(f"{p}: is a directory, expected a file path")
        parent = path.parent if str(path.parent) else Path(".")
        if parent.exists() and not os.access(parent, os.W_OK):
            raise ConfigError(f"{p}: directory {parent} is not writable")


def cmd_list(args: argparse.Namespace) -> int:
    from upes_twin.control import controller
    from upes_twin.sim.scenario import bundled, load_scenario

    print("Bundled scenarios:")
    for name in bundled():
        scn, _ = load_scenario(name)
        print(f"  {name:<26} {scn.description}")
    print("\nInstalled controllers (upes-twin describe NAME for parameters):")
    for name in controller.available():
        cls = controller.controller_class(name)
        doc = (cls.__doc__ or "").strip().splitlines()
        print(f"  {name:<12} {doc[0] if doc else ''}")
        for kind, gains in cls.DEFAULTS.items():
            print(f"    {kind:<9} " + ", ".join(f"{k}={v}" for k, v in gains.items()))
    return 0


def cmd_describe(args: argparse.Namespace) -> int:
    from upes_twin.control import controller

    print(controller.describe(args.controller))
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    from upes_twin.params import load_params, to_toml

    text = to_toml(load_params(args.params))
    if args.out:
        from upes_twin.files import atomic_write

        atomic_write(Path(args.out), text)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)
    return 0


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
    _check_writable(args.json, args.save)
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
    _json_out(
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


def cmd_batch(args: argparse.Namespace) -> int:
    from upes_twin.experiments.report import table
    from upes_twin.sim.batch import Job, run_many, summary_rows, write_summary
    from upes_twin.sim.scenario import expand_sweep, load_scenario

    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out {out_dir}: exists and is not a directory")
    jobs = []
    for name in args.scenarios:
        scn, path = load_scenario(name)
        for variant in expand_sweep(scn):
            rrd = str(out_dir / f"{_safe(variant.name)}.rrd") if args.rrd else None
            jobs.append(Job(variant.model_dump(), str(path), args.controller, args.seed, rrd))
    outcomes = run_many(jobs, args.jobs, progress=not args.quiet)
    csv_path, json_path = write_summary(outcomes, out_dir)
    rows = summary_rows(outcomes)
    print(
        table(
            ["scenario", "joint", "status", "max |e| [N]", "RMSE [N]", "error"],
            [
                [
                    r["scenario"],
                    r["joint"],
                    r["status"],
                    r.get("max_abs_error_N"),
                    r.get("rmse_N"),
                    r["error"],
                ]
                for r in rows
            ],
        )
    )
    print(f"wrote {csv_path} and {json_path}")
    failed = sum(not o.ok for o in outcomes)
    if failed:
        print(f"{failed} of {len(outcomes)} run(s) failed; see the error column", file=sys.stderr)
    return 0


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.=" else "_" for c in name)


def cmd_reproduce(args: argparse.Namespace) -> int:
    from upes_twin.experiments.report import reproduction_tables
    from upes_twin.experiments.reproduce import reproduce

    _check_writable(args.json)
    out_dir = Path(args.out) if args.out else None
    report = reproduce(out_dir, args.jobs, progress=not args.quiet, assist=not args.no_assist)
    print(reproduction_tables(report))
    _json_out(args.json, report)
    if out_dir:
        from upes_twin.files import atomic_write

        atomic_write(out_dir / "report.json", json.dumps(report, indent=2) + "\n")
        atomic_write(out_dir / "report.txt", reproduction_tables(report) + "\n")
        print(f"wrote {out_dir}/report.json, report.txt and one .rrd per experiment")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from upes_twin.sim.bench import bench, bench_table

    _check_writable(args.json)
    result = bench(duration_s=args.duration, max_processes=args.jobs)
    print(bench_table(result))
    _json_out(args.json, result)
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from upes_twin.viewer.recording import replay

    path = Path(args.file)
    if not path.is_file():
        raise ConfigError(f"{path}: file not found")
    return replay(path, web=args.web) or 0


def build_parser() -> argparse.ArgumentParser:
    import rerun as rr

    parser = _Parser(prog="upes-twin", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("list", help="bundled scenarios and installed controllers")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("describe", help="a controller's parameters, defaults and analysis")
    p.add_argument("controller")
    p.set_defaults(func=cmd_describe)

    p = sub.add_parser("params", help="write the parameter file with units and sources")
    p.add_argument("--params", help="start from this parameter file instead of the defaults")
    p.add_argument("--out", help="write to this file instead of stdout")
    p.set_defaults(func=cmd_params)

    p = sub.add_parser("run", help="run one scenario and print its metrics")
    p.add_argument("scenario", help="bundled scenario name or path to a .toml file")
    p.add_argument("--controller", help="use this controller on every driven joint")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--params", help="parameter file (TOML) instead of the scenario's")
    p.add_argument("--duration", type=float, help="override the duration [s]")
    p.add_argument("--json", help="write the metrics to this JSON file")
    p.add_argument("--progress", action="store_true", help="print simulated time as it runs")
    rr.script_add_args(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("batch", help="run scenarios (and their sweeps) in parallel, headless")
    p.add_argument("scenarios", nargs="+", help="bundled names or paths")
    p.add_argument("--jobs", type=int, help="worker processes (default: one per core)")
    p.add_argument("--out", default="out/batch", help="directory for summary.csv/json and .rrd")
    p.add_argument("--rrd", action="store_true", help="write one .rrd per run into --out")
    p.add_argument("--controller", help="use this controller on every driven joint")
    p.add_argument("--seed", type=int, help="override every scenario's seed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_batch)

    p = sub.add_parser("reproduce", help="Tables 4 and 6 and the jump tests, paper vs twin")
    p.add_argument("--json", help="write the report (JSON) to this file")
    p.add_argument("--out", help="directory for report.json, report.txt and the .rrd files")
    p.add_argument("--jobs", type=int, help="worker processes (default: one per core)")
    p.add_argument(
        "--no-assist",
        action="store_true",
        help="leave out the muscle-effort family of Sec. 5.3 (about 15 s on 2 cores)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("bench", help="cost of the twin against bare MuJoCo stepping")
    p.add_argument("--json", help="write the measurements to this JSON file")
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    p.add_argument("--jobs", type=int, help="largest number of processes for the batch speed-up")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("replay", help="open a recording in the Rerun viewer")
    p.add_argument("file", help=".rrd file")
    p.add_argument("--web", action="store_true", help="serve the web viewer on localhost")
    p.set_defaults(func=cmd_replay)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `upes-twin` command."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    # The twin's arrays are tiny: BLAS threads only spin, and in batch workers they oversubscribe
    # the cores (2 workers on 2 cores: 1.45x instead of 1.8x). Set before numpy is imported.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "jobs", None) is not None and args.jobs < 1:
        parser.error(f"--jobs: must be >= 1 (got {args.jobs})")
    try:
        if getattr(args, "stdout", False):  # the .rrd stream owns stdout: text goes to stderr
            with contextlib.redirect_stdout(sys.stderr):
                return args.func(args)
        return args.func(args)
    except ConfigError as err:
        sys.stderr.write(f"upes-twin: error: {err}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("upes-twin: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
