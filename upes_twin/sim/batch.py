"""Headless batch evaluation: many scenario runs in parallel processes, one summary table."""

from __future__ import annotations

import csv
import json
import os
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from upes_twin.errors import ConfigError
from upes_twin.files import atomic_write


@dataclass(frozen=True)
class Job:
    """One run: a validated scenario (as data), where it came from, and run options."""

    scenario: dict[str, Any]
    where: str | None = None
    controller: str | None = None
    seed: int | None = None
    rrd: str | None = None  # path of the .rrd to write, if any


@dataclass
class Outcome:
    """What a job gave: metrics per driven joint, or the error that stopped it."""

    name: str
    ok: bool
    seconds: float
    metrics: dict[str, dict[str, float]] = field(default_factory=dict)
    controllers: dict[str, str] = field(default_factory=dict)
    paper: dict[str, Any] = field(default_factory=dict)
    error: str = ""
    rrd: str | None = None


def run_job(job: Job) -> Outcome:
    """Run one job; any failure becomes an Outcome with its one-line error."""
    from upes_twin.sim.scenario import parse_scenario
    from upes_twin.sim.simulation import run

    name = str(job.scenario.get("name", "?"))
    start = time.perf_counter()
    try:
        scn = parse_scenario(job.scenario, job.where or name)
        res = run(
            scn, Path(job.where) if job.where else None, seed=job.seed, controller=job.controller
        )
        if job.rrd:
            from upes_twin.viewer import save_run

            save_run(res, Path(job.rrd))
        return Outcome(
            scn.name,
            True,
            time.perf_counter() - start,
            res.metrics,
            res.controllers,
            dict(scn.paper),
            rrd=job.rrd,
        )
    except ConfigError as err:
        return Outcome(name, False, time.perf_counter() - start, error=str(err))
    except Exception as err:  # a failing run is reported, the others go on
        where = traceback.extract_tb(err.__traceback__)[-1]
        return Outcome(
            name,
            False,
            time.perf_counter() - start,
            error=f"{type(err).__name__}: {err} ({Path(where.filename).name}:{where.lineno})",
        )


def run_many(
    jobs: Sequence[Job],
    processes: int | None = None,
    progress: bool = True,
    on_done: Callable[[Outcome], None] | None = None,
    in_process: bool = True,
) -> list[Outcome]:
    """Run jobs in ``processes`` worker processes (default: one per core), in the input order.

    With one process the jobs run in this process unless ``in_process`` is False (the benchmark
    compares worker pools of every size on equal terms).
    """
    processes = max(1, min(processes or os.cpu_count() or 1, len(jobs) or 1))
    results: list[Outcome | None] = [None] * len(jobs)
    bar = tqdm(total=len(jobs), unit="run", disable=not progress, dynamic_ncols=True)
    if processes == 1 and in_process:
        for i, job in enumerate(jobs):
            results[i] = run_job(job)
            _done(bar, results[i], on_done)
    else:
        with ProcessPoolExecutor(max_workers=processes) as pool:
            futures = {pool.submit(run_job, job): i for i, job in enumerate(jobs)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                _done(bar, results[futures[fut]], on_done)
    bar.close()
    return [r for r in results if r is not None]


def _done(bar: tqdm, outcome: Outcome, on_done: Callable[[Outcome], None] | None) -> None:
    bar.set_postfix_str(f"{outcome.name}: {'ok' if outcome.ok else 'FAILED'}", refresh=False)
    bar.update(1)
    if on_done:
        on_done(outcome)


def summary_rows(outcomes: Sequence[Outcome]) -> list[dict[str, Any]]:
    """One row per (run, driven joint), failed runs as one row with their error."""
    rows = []
    for out in outcomes:
        if not out.ok:
            rows.append(
                {
                    "scenario": out.name,
                    "joint": "",
                    "controller": "",
                    "status": "failed",
                    "error": out.error,
                    "seconds": round(out.seconds, 3),
                }
            )
            continue
        for joint, m in out.metrics.items():
            rows.append(
                {
                    "scenario": out.name,
                    "joint": joint,
                    "controller": out.controllers.get(joint, ""),
                    "status": "ok",
                    "error": "",
                    "seconds": round(out.seconds, 3),
                    **m,
                    **({"rrd": out.rrd} if out.rrd else {}),
                }
            )
    return rows


def write_summary(outcomes: Sequence[Outcome], out_dir: Path) -> tuple[Path, Path]:
    """summary.csv and summary.json in ``out_dir``."""
    rows = summary_rows(outcomes)
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    import io

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys)
    writer.writeheader()
    writer.writerows(rows)
    csv_path, json_path = out_dir / "summary.csv", out_dir / "summary.json"
    atomic_write(csv_path, buf.getvalue())
    atomic_write(json_path, json.dumps(rows, indent=2) + "\n")
    return csv_path, json_path
