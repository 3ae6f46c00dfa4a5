"""`upes-twin batch` and `upes-twin reproduce`: many runs in parallel processes, one summary."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from upes_twin.cli.common import check_writable, json_out, safe_name
from upes_twin.errors import ConfigError
from upes_twin.files import atomic_write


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
            rrd = str(out_dir / f"{safe_name(variant.name)}.rrd") if args.rrd else None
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


def cmd_reproduce(args: argparse.Namespace) -> int:
    from upes_twin.experiments.report import reproduction_tables
    from upes_twin.experiments.reproduce import reproduce

    check_writable(args.json, args.markdown)
    out_dir = Path(args.out) if args.out else None
    report = reproduce(out_dir, args.jobs, progress=not args.quiet, assist=not args.no_assist)
    print(reproduction_tables(report))
    json_out(args.json, report)
    if out_dir:
        atomic_write(out_dir / "report.json", json.dumps(report, indent=2) + "\n")
        atomic_write(out_dir / "report.txt", reproduction_tables(report) + "\n")
        print(f"wrote {out_dir}/report.json, report.txt and one .rrd per experiment")
    if args.markdown:
        from upes_twin.experiments.reproduction_doc import write_markdown

        write_markdown(report, Path(args.markdown))
        print(f"wrote {args.markdown}")
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register batch and reproduce."""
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
    p.add_argument("--markdown", help="write the report as Markdown (docs/reproduction.md)")
    p.add_argument("--out", help="directory for report.json, report.txt and the .rrd files")
    p.add_argument("--jobs", type=int, help="worker processes (default: one per core)")
    p.add_argument(
        "--no-assist",
        action="store_true",
        help="leave out the muscle-effort family of Sec. 5.3 (about 15 s on 2 cores)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_reproduce)
