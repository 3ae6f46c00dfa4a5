"""Headless batch evaluation: many scenario runs in parallel processes, one summary table."""

from __future__ import annotations

import csv
import functools
import glob
import hashlib
import json
import os
import signal
import sys
import textwrap
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sized
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from tqdm import tqdm

from upes_twin import interrupts
from upes_twin.batch.stopping import GRACE_S, POLL_S, CtrlC, Interrupted
from upes_twin.errors import ConfigError, ControllerFailure

A = TypeVar("A")
R = TypeVar("R")


@dataclass(frozen=True)
class Job:
    """One run: a validated scenario (as data), where it came from, and run options."""

    scenario: dict[str, Any]
    where: str | None = None
    controller: str | None = None
    seed: int | None = None
    rrd: str | None = None  # path of the .rrd to write, if any
    key: str = ""  #: the run's :func:`run_key`, carried into its outcome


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
    interrupted: bool = False  #: stopped by Ctrl-C before it finished
    #: The safety supervisor's report (:func:`upes_twin.sim.simulation.safety_report`).
    safety: dict[str, Any] = field(default_factory=dict)
    key: str = ""  #: the job's :func:`run_key`


def run_job(job: Job) -> Outcome:
    """Run one job; any failure becomes an Outcome with its one-line error."""
    from upes_twin.sim.scenario import parse_scenario
    from upes_twin.sim.simulation import run

    name = str(job.scenario.get("name", "?"))
    start = time.perf_counter()
    try:
        scn = parse_scenario(job.scenario, job.where or name)
        res = run(
            scn,
            Path(job.where) if job.where else None,
            seed=job.seed,
            controller=job.controller,
            record_signals=bool(job.rrd),  # the controllers' signals only go into a recording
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
            safety=res.safety,
            key=job.key,
        )
    except (ConfigError, ControllerFailure) as err:  # one line that already says where
        return Outcome(name, False, time.perf_counter() - start, error=str(err), key=job.key)
    except Exception as err:  # a failing run is reported, the others go on
        where = traceback.extract_tb(err.__traceback__)[-1]
        return Outcome(
            name,
            False,
            time.perf_counter() - start,
            error=f"{type(err).__name__}: {err} ({Path(where.filename).name}:{where.lineno})",
            key=job.key,
        )


#: Jobs handed to the pool per worker process at a time: each worker has its next job queued,
#: and a stream of a million jobs is never held at once.
WINDOW_PER_PROCESS = 2


def _init_worker(parent: int) -> None:
    """Worker set-up: Ctrl-C and SIGTERM are the parent's to handle (it ends the workers), and the
    worker ends with its parent (even one killed by SIGKILL); one BLAS thread, in the libraries a
    forked worker has from its parent (loaded before the environment could say so, when the
    batch runs from Python) and in those it loads afresh: after each run's set-up an idle
    BLAS thread would spin for about 0.1 s on the core the other worker runs on."""
    for signum in interrupts.SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, set(interrupts.SIGNALS))
    interrupts.end_with_parent(parent)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def pool_map(
    fn: Callable[[A], R],
    args: Iterable[A],
    processes: int | None = None,
    *,
    total: int | None = None,
    progress: bool = True,
    unit: str = "run",
    describe: Callable[[R], str] | None = None,
    on_done: Callable[[R], None] | None = None,
    in_process: bool = True,
    backend: str = "process",
    address: str | None = None,
    collect: bool = True,
) -> list[R]:
    """``fn`` over a stream of arguments in ``processes`` worker processes (default: one per core),
    with a progress bar; the results in the input order.

    ``fn`` and the arguments must be picklable. The stream is read as workers free up (at most
    :data:`WINDOW_PER_PROCESS` jobs per worker in flight). ``total`` (default ``len(args)`` if it
    has one) sizes the bar and caps the workers; ``describe(result)`` is shown beside the bar and
    ``on_done(result)`` called as each result arrives. With one process ``fn`` runs in this
    process unless ``in_process`` is False.

    ``backend`` ``"ray"`` runs on the Ray cluster at ``address`` (or a local one of
    ``processes`` CPUs, started once per process), with the same results
    (:mod:`~upes_twin.batch.backends`). ``collect=False`` keeps no result: they reach
    ``on_done`` only, the call returns an empty list, and a stream of any length runs in flat
    memory.

    Ctrl-C or SIGTERM raises :class:`Interrupted` (unless the work was done when it came): queued
    jobs are dropped, the running ones get :data:`GRACE_S` to finish (a second signal: none),
    then their workers are killed; no worker outlives the call, nor its parent (on Ray, the
    actors of a call that finished serve the next call).
    """
    from upes_twin.batch.backends import check_backend, map_ray

    check_backend(backend, address)
    if total is None and isinstance(args, Sized):
        total = len(args)
    bar = tqdm(total=total, unit=unit, disable=not progress, dynamic_ncols=True)
    done: dict[int, R] = {}

    def finished(i: int, result: R) -> None:
        if collect:
            done[i] = result
        if describe:
            bar.set_postfix_str(describe(result), refresh=False)
        bar.update(1)
        if on_done:
            on_done(result)

    try:
        if backend == "ray":
            map_ray(fn, args, processes, finished, address, total)
        else:
            processes = max(1, min(processes or os.cpu_count() or 1, total or sys.maxsize))
            if processes == 1 and in_process:
                _map_here(fn, args, finished)
            else:
                _map_pool(fn, args, processes, finished)
    except Interrupted as stop:
        stop.done = [(i, done[i]) for i in sorted(done)]
        raise
    finally:
        bar.close()
    return [done[i] for i in sorted(done)]


def _map_here(fn: Callable[[A], R], args: Iterable[A], finished: Callable[[int, R], None]) -> None:
    current: list[tuple[int, A]] = []
    try:
        for i, arg in enumerate(args):
            current = [(i, arg)]
            finished(i, fn(arg))
            current = []
    except KeyboardInterrupt:
        raise Interrupted([], current) from None


def _map_pool(
    fn: Callable[[A], R],
    args: Iterable[A],
    processes: int,
    finished: Callable[[int, R], None],
) -> None:
    stream = enumerate(args)
    running: dict[Future[R], tuple[int, A]] = {}
    exhausted = False

    def feed(n: int) -> None:
        nonlocal exhausted
        for _ in range(n):
            item = next(stream, None)
            if item is None:
                exhausted = True
                return
            running[pool.submit(fn, item[1])] = item

    pool = ProcessPoolExecutor(
        max_workers=processes, initializer=_init_worker, initargs=(os.getpid(),)
    )
    try:
        with CtrlC() as ctrl_c:
            for _ in range(WINDOW_PER_PROCESS * processes):
                with interrupts.blocked():  # the first submit forks the workers
                    feed(1)
                if ctrl_c.count or exhausted:
                    break
            while running and not ctrl_c.count:
                ready, _ = wait(running, timeout=POLL_S, return_when=FIRST_COMPLETED)
                for fut in ready:
                    finished(running.pop(fut)[0], fut.result())
                if not ctrl_c.count:
                    feed(len(ready))
            if ctrl_c.count:
                _stop(pool, running, finished, ctrl_c)
                if running or not exhausted:  # else the work was done when the signal came
                    raise Interrupted([], sorted(running.values(), key=lambda x: x[0]))
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _stop(
    pool: ProcessPoolExecutor,
    running: dict[Future[Any], tuple[int, Any]],
    finished: Callable[[int, Any], None],
    ctrl_c: CtrlC,
) -> None:
    """Drop the queued jobs, give the running ones :data:`GRACE_S` (none after a second Ctrl-C),
    kill the workers; results that arrived meanwhile go to ``finished`` and out of ``running``."""
    workers = list(pool._processes.values())  # no public handle on the workers
    pool.shutdown(wait=False, cancel_futures=True)
    end = time.monotonic() + GRACE_S
    while ctrl_c.count < 2 and time.monotonic() < end and not all(f.done() for f in running):
        wait(running, timeout=POLL_S)
    for proc in workers:
        proc.kill()
    for proc in workers:
        proc.join()
    for fut in list(running):
        if fut.done() and not fut.cancelled() and fut.exception() is None:
            finished(running.pop(fut)[0], fut.result())


def run_many(
    jobs: Iterable[Job],
    processes: int | None = None,
    progress: bool = True,
    on_done: Callable[[Outcome], None] | None = None,
    in_process: bool = True,
    total: int | None = None,
    backend: str = "process",
    address: str | None = None,
    collect: bool = True,
) -> list[Outcome]:
    """Run jobs with :func:`pool_map` (a stream of jobs is read as workers free up), in the input
    order. On Ctrl-C :class:`Interrupted` carries the finished outcomes and the unfinished jobs.

    With one process the jobs run in this process unless ``in_process`` is False (the benchmark
    compares worker pools of every size on equal terms). ``backend``, ``address`` and
    ``collect`` as for :func:`pool_map`.
    """
    return pool_map(
        run_job,
        jobs,
        processes,
        total=total,
        progress=progress,
        describe=lambda o: f"{o.name}: {'ok' if o.ok else 'FAILED'}",
        on_done=on_done,
        in_process=in_process,
        backend=backend,
        address=address,
        collect=collect,
    )


def interrupted(job: Job) -> Outcome:
    """The outcome of a job that Ctrl-C or SIGTERM stopped before it finished."""
    return Outcome(
        str(job.scenario.get("name", "?")),
        False,
        0.0,
        error=f"stopped by {interrupts.name()} before it finished",
        interrupted=True,
    )


def discard_unfinished(jobs: Iterable[Job], since: float) -> None:
    """After Ctrl-C, what the killed workers of unfinished jobs left of their .rrd files: the
    temporary files are removed, a recording finished after ``since`` (a time.time()) whose run
    was never reported is removed, and an older recording that was renamed aside while being
    replaced (:func:`upes_twin.files.move_into_place`) is put back."""
    for job in jobs:
        if not job.rrd:
            continue
        path = Path(job.rrd)
        pattern = f".{glob.escape(path.name)}.*.tmp"
        for tmp in path.parent.glob(pattern):
            tmp.unlink(missing_ok=True)
        if path.is_file() and path.stat().st_mtime >= since:
            path.unlink()
        for old in path.parent.glob(pattern + ".old"):
            if path.exists():
                old.unlink(missing_ok=True)
            else:
                old.rename(path)


def run_key(
    scn: Any, where: Path | None = None, controller: str | None = None, seed: int | None = None
) -> str:
    """A stable hash (hex) of everything a run's numbers depend on: the resolved scenario, the
    plant parameters it resolves to, the seed and each driven joint's controller and validated
    gains (``controller`` and ``seed`` override the scenario's, as in ``batch``). Two runs with
    the same key give the same metrics; ``batch --resume`` matches finished runs by it."""
    from upes_twin.control.controller import controller_params
    from upes_twin.joints import joint_kind

    gains = {}
    for spec in scn.joint:
        name = controller or scn.controller_of(spec)
        try:
            values = controller_params(name, joint_kind(spec.name), spec.gains).model_dump()
        except ConfigError:  # the run will fail and report it; the key is what was asked for
            values = dict(spec.gains)
        gains[spec.name] = [name, values]
    plant = {k: v for k, v in scn.overrides.items() if not k.startswith("joint.")}
    inputs = [str(where) if where else None, scn.params, scn.wearer, scn.load, plant]
    data = {
        "scenario": scn.model_dump(mode="json"),
        "params": _params_digest(json.dumps(inputs, sort_keys=True)),
        "seed": scn.seed if seed is None else seed,
        "controllers": gains,
    }
    text = json.dumps(data, sort_keys=True, allow_nan=True)
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


@functools.lru_cache(maxsize=256)
def _params_digest(inputs: str) -> str:
    """Digest of the plant parameters that a scenario's (where, params file, wearer, load, plant
    overrides) resolve to (a sweep's runs share a few: each is resolved once)."""
    from upes_twin.sim.scenario import scenario_params

    where, params, wearer, load, overrides = json.loads(inputs)
    try:
        stub = _stub_scenario(params, wearer, load, overrides)
        resolved = scenario_params(stub, Path(where) if where else None).model_dump(mode="json")
    except ConfigError as err:  # the run will fail and say why
        resolved = {"error": str(err)}
    text = json.dumps(resolved, sort_keys=True, allow_nan=True)
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def _stub_scenario(params: Any, wearer: Any, load: Any, overrides: dict[str, Any]) -> Any:
    """A scenario with only the fields that set the plant parameters."""
    from upes_twin.sim.scenario import Scenario

    return Scenario.model_construct(
        name="key", params=params, wearer=wearer, load=load, overrides=overrides
    )


#: A batch's results, one JSON line per finished run (an :class:`Outcome`), in the order they
#: finished; and the same as CSV rows (:data:`RESULT_COLUMNS`), both appended as runs finish.
RESULTS, RESULTS_CSV = "results.jsonl", "results.csv"

#: Columns of results.csv (summary.csv has every column a row has).
RESULT_COLUMNS = (
    "scenario",
    "joint",
    "controller",
    "status",
    "error",
    "seconds",
    "max_abs_error_N",
    "rmse_N",
    "overshoot_N",
    "undershoot_N",
    "zero_crossings",
    "settling_s",
    "saturated_s",
    "trip",
    "trip_time_s",
    "time_to_safe_s",
    "peak_force_N",
    "peak_speed_rad_s",
    "rrd",
)


class ResultStream:
    """The finished runs of a batch in ``out_dir``, appended to :data:`RESULTS` and
    :data:`RESULTS_CSV` as they arrive, each line flushed, so a batch killed at any point (even by
    SIGKILL) keeps every run that finished. Only a byte offset per run is held in memory.

    ``resume``: the runs already in the file are kept (a line cut short by a kill is dropped) and
    :meth:`find` finds them by key; otherwise the files start empty.
    """

    def __init__(self, out_dir: Path, resume: bool = False) -> None:
        self.path, self.csv_path = out_dir / RESULTS, out_dir / RESULTS_CSV
        self._offsets: dict[str, int] = {}
        if resume:
            self._read()
        else:
            self.path.write_bytes(b"")
        self._rewrite_csv()
        self._out = self.path.open("ab")
        self._csv = self.csv_path.open("a", newline="")
        self._rows = csv.DictWriter(self._csv, RESULT_COLUMNS, restval="", extrasaction="ignore")
        self._in = self.path.open("rb")

    def __len__(self) -> int:
        return len(self._offsets)

    def __contains__(self, key: str) -> bool:
        return key in self._offsets

    def _read(self) -> None:
        """Offsets of the complete lines; the file is cut after the last one."""
        good = 0
        with self.path.open("rb") as f:
            for line in f:
                try:
                    key = json.loads(line)["key"]
                except (ValueError, KeyError, TypeError):
                    break
                if not line.endswith(b"\n"):
                    break
                self._offsets[key] = good
                good += len(line)
        with self.path.open("r+b") as f:
            f.truncate(good)

    def _rewrite_csv(self) -> None:
        """results.csv from results.jsonl (after a kill the CSV may lack the last run)."""
        with self.path.open("rb") as f, self.csv_path.open("w", newline="") as out:
            writer = csv.DictWriter(out, RESULT_COLUMNS, restval="", extrasaction="ignore")
            writer.writeheader()
            for line in f:
                writer.writerows(summary_rows([Outcome(**json.loads(line))]))

    def add(self, outcome: Outcome) -> None:
        """Append a finished run (a stopped one is not finished: it runs again on resume)."""
        line = (json.dumps(asdict(outcome), allow_nan=True) + "\n").encode()
        offset = self._out.seek(0, os.SEEK_END)
        self._out.write(line)
        self._out.flush()
        self._offsets[outcome.key] = offset
        self._rows.writerows(summary_rows([outcome]))
        self._csv.flush()

    def find(self, key: str) -> Outcome | None:
        """The finished run of ``key`` (the latest, if it ran twice), read back from the file."""
        offset = self._offsets.get(key)
        if offset is None:
            return None
        self._in.seek(offset)
        return Outcome(**json.loads(self._in.readline()))

    def close(self) -> None:
        for f in (self._out, self._csv, self._in):
            f.close()


def summary_rows(outcomes: Iterable[Outcome]) -> Iterator[dict[str, Any]]:
    """One row per (run, driven joint): metrics and the supervisor's trip of the joint; failed
    runs as one row with their error. Lazily."""
    for out in outcomes:
        if not out.ok:
            yield {
                "scenario": out.name,
                "joint": "",
                "controller": "",
                "status": "interrupted" if out.interrupted else "failed",
                "error": out.error,
                "seconds": round(out.seconds, 3),
            }
            continue
        trips = {t["joint"]: t for t in out.safety.get("trips", [])}
        for joint, m in out.metrics.items():
            trip = trips.get(joint, {})
            yield {
                "scenario": out.name,
                "joint": joint,
                "controller": out.controllers.get(joint, ""),
                "status": "ok",
                "error": "",
                "seconds": round(out.seconds, 3),
                **m,
                "trip": trip.get("reason", ""),
                "trip_time_s": trip.get("time_s"),
                "time_to_safe_s": out.safety.get("time_to_safe_s", {}).get(joint),
                "peak_force_N": out.safety.get("peak_force_N", {}).get(joint),
                "peak_speed_rad_s": out.safety.get("peak_speed_rad_s", {}).get(joint),
                **({"rrd": out.rrd} if out.rrd else {}),
            }


def write_summary(outcomes: Iterable[Outcome], out_dir: Path) -> tuple[Path, Path]:
    """summary.csv and summary.json in ``out_dir``, each written whole (through a temporary
    file). ``outcomes`` is read twice (the JSON, which gives the CSV's columns, then the CSV), a
    row at a time: a re-iterable view of a stream keeps the memory flat."""
    keys: dict[str, None] = {}
    csv_path, json_path = out_dir / "summary.csv", out_dir / "summary.json"
    with _whole(json_path) as f:  # as json.dumps(rows, indent=2), a row at a time
        sep = "[\n"
        for row in summary_rows(outcomes):
            keys.update(dict.fromkeys(row))
            f.write(sep + textwrap.indent(json.dumps(row, indent=2), "  "))
            sep = ",\n"
        f.write("[]\n" if sep == "[\n" else "\n]\n")
    with _whole(csv_path) as f:  # its columns: every key a row has
        writer = csv.DictWriter(f, fieldnames=list(keys))
        writer.writeheader()
        writer.writerows(summary_rows(outcomes))
    return csv_path, json_path


@contextmanager
def _whole(path: Path) -> Iterator[Any]:
    """A text file to write that appears at ``path`` whole, or not at all, with the mode of any
    other output (0666 less the umask; mkstemp's would be 0600)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
    try:
        with os.fdopen(fd, "w", newline="") as f:
            yield f
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
