"""`upes-twin bench`: what the twin costs per simulated second, measured in one process run.

Compared on the same compiled model and the same simulated time (the bilateral scenario,
4 joints, 1 kHz physics, 200 Hz IPSMC-LESO):

- ``bare_loop``: MuJoCo alone, ``mj_step`` called once per physics step from Python (the least a
  closed loop driven from Python can cost);
- ``bare_nstep``: MuJoCo alone, all steps in one ``mj_step(m, d, nstep=N)`` call;
- ``twin``: the full closed-loop run (pneumatics, sensors, controllers, metrics);
- ``twin_rrd``: the same run recorded into an .rrd file as ``upes-twin run --save`` does it
  (:func:`upes_twin.viewer.run_recorded`);
- batch speed-up: the same set of runs (8 per process at the most) on worker pools of 1..N
  processes, pool start-up included;
- the loop in its own states (:mod:`upes_twin.tools.bench_loop`): on three scenarios the
  closed loop against bare ``mj_step`` replaying the run's recorded states (the final ``qpos``
  equal bit for bit), the per-sample path beside it, and the budget per sample by piece;
- the batch against the ceiling: 32 runs of 20 s on 2 processes against MuJoCo's
  ``rollout.Rollout(nthread=2)`` stepping the same simulated time;
- start-up, the time a user waits for a command: whole processes of ``upes-twin --help``,
  ``list`` and a 1 s ``run``, against ``python -c "import mujoco, numpy"`` (the least any command
  of the twin loads), in interleaved rounds; wall and CPU time, best and median.

Each figure is the best of several rounds (the least disturbed by the machine), each round
running every measure of its group in turn: the four single-process ones, the worker pools.
Beside them, what else the machine did meanwhile (Linux): the CPU used by other processes and
stolen by the hypervisor, in cores. The recording needs the second core (Rerun encodes,
compresses and writes on its own threads), the 2-process pool both: a busy machine inflates those
ratios, and the table says so.
"""

from __future__ import annotations

import os
import resource
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import mujoco

from upes_twin.batch.engine import Job, run_many
from upes_twin.params import with_overrides
from upes_twin.plant.twin import Twin
from upes_twin.reproduction.report import table
from upes_twin.sim.scenario import load_scenario, scenario_params
from upes_twin.sim.simulation import run

BENCH_SCENARIO = "bilateral_260"
#: Cores of other work (other processes' CPU plus stolen time) above which the table warns that
#: the ratios may be inflated: a tenth of the second core the recording and the pool rely on.
BUSY_MACHINE_CORES = 0.1
#: The start-up yardstick: what every command of the twin imports at the least.
STARTUP_BASELINE = ("-c", "import mujoco, numpy")
#: Commands of the start-up section: arguments of `upes-twin` and the largest median ratio to the
#: yardstick that a user should feel (None: no target).
STARTUP_COMMANDS: dict[str, tuple[tuple[str, ...], float | None]] = {
    "help": (("--help",), None),
    "list": (("list",), 1.5),
    "run_1s": (("run", "noload_shoulder_260", "--duration", "1", "--headless"), 3.0),
}


def _cpu_seconds() -> tuple[float, float, float] | None:
    """CPU time so far [s]: every CPU's busy time, the time stolen by the hypervisor, and this
    process's with its finished children's; None without ``/proc/stat`` (not Linux)."""
    try:
        with open("/proc/stat") as f:
            ticks = [int(x) for x in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return None
    user, nice, system, _idle, _iowait, irq, softirq, steal = ticks
    hz = os.sysconf("SC_CLK_TCK")
    own = os.times()
    mine = own.user + own.system + own.children_user + own.children_system
    return (user + nice + system + irq + softirq) / hz, steal / hz, mine


def _machine_load(measure: Callable[[], Any]) -> tuple[Any, dict[str, float] | None]:
    """``measure()`` and, over it, the cores of CPU other processes used and the hypervisor
    stole (CPU seconds per wall second)."""
    before, start = _cpu_seconds(), time.perf_counter()
    out = measure()
    after, wall = _cpu_seconds(), time.perf_counter() - start
    if before is None or after is None:
        return out, None
    busy, stolen, mine = (b - a for a, b in zip(before, after, strict=True))
    return out, {"other_cores": max(0.0, busy - mine) / wall, "stolen_cores": stolen / wall}


def _process_seconds(argv: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall and CPU (user + system, the kernel's account of the finished child) seconds of one
    whole process, from its start to its exit; RuntimeError with its stderr if it fails."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(argv, stdin=subprocess.DEVNULL, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)}: exit {proc.returncode}: {proc.stderr.strip()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def startup(runs: int = 5) -> dict[str, Any]:
    """Start-up of the yardstick and of the commands of :data:`STARTUP_COMMANDS`: ``runs``
    interleaved rounds after one not counted (disk caches, numba's cache). Per process: best and
    median wall and CPU seconds, and the median over the rounds of each round's ratio to the
    yardstick's (pairing keeps the ratio fair when the machine's speed drifts).

    The processes run with Python's bytecode cache on, as an installed package has it: with
    ``PYTHONDONTWRITEBYTECODE`` set, every start would compile the twin's sources again (about
    0.06 s of ``list``), which no user of a wheel waits for. ``MUJOCO_GL`` is left out as well:
    the yardstick is ``import mujoco`` for a user who chose no OpenGL backend (the twin's
    commands set ``MUJOCO_GL=disable`` themselves; MuJoCo's import is a little faster so)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONDONTWRITEBYTECODE", "MUJOCO_GL")}
    argvs = {"yardstick": [sys.executable, *STARTUP_BASELINE]}
    for name, (args, _) in STARTUP_COMMANDS.items():
        argvs[name] = [sys.executable, "-m", "upes_twin.cli.main", *args]
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in argvs}
    for round_ in range(runs + 1):
        for name, argv in argvs.items():
            measured = _process_seconds(argv, env)
            if round_:
                times[name].append(measured)
    processes: dict[str, dict[str, Any]] = {}
    for name, pairs in times.items():
        wall, cpu = ([p[i] for p in pairs] for i in (0, 1))
        m = processes[name] = {
            "wall_best_s": min(wall),
            "wall_median_s": statistics.median(wall),
            "cpu_best_s": min(cpu),
            "cpu_median_s": statistics.median(cpu),
        }
        if name in STARTUP_COMMANDS:
            base = times["yardstick"]
            for i, kind in enumerate(("wall", "cpu")):
                m[f"{kind}_ratio"] = statistics.median(
                    p[i] / b[i] for p, b in zip(pairs, base, strict=True)
                )
            m["target_ratio"] = STARTUP_COMMANDS[name][1]
    return {
        "runs": runs,
        "yardstick": shlex.join(["python", *STARTUP_BASELINE]),
        "processes": processes,
    }


#: What a controller's update may cost per call [s]: at 200 Hz on 4 joints the loop has 5 ms per
#: sample for everything, and the twin's own per-sample work is about 10 us (bench above).
UPDATE_TARGET_S = 5e-6


def controller_updates(calls: int = 20000, repeats: int = 3) -> dict[str, float]:
    """Best time of one ``update`` call [s] for every installed controller (shoulder defaults, a
    force error of 1 N)."""
    import timeit

    from upes_twin.control import controller as registry

    out = {}
    for name in registry.available():
        ctrl = registry.create(name, "shoulder", 0.005)
        ctrl.update(0.0, 100.0, 100.0, 0.0, 0.0)
        call = partial(ctrl.update, 0.0, 100.0, 101.0, 2.0, 0.1)
        runs = timeit.repeat(call, number=calls, repeat=repeats)
        out[name] = min(runs) / calls
    return out


def _best_interleaved(fns: dict[str, Callable[[], Any]], repeats: int) -> dict[str, float]:
    """The best wall time [s] of each of ``fns`` over ``repeats`` rounds, each round running every
    function once in turn (so a slow spell of the machine hits all of them, not one)."""
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - start)
    return best


def bench(
    duration_s: float = 20.0,
    max_processes: int | None = None,
    repeats: int = 5,
    batch_repeats: int = 5,
    startup_runs: int = 5,
    same_state_repeats: int = 5,
    rollout_repeats: int = 3,
) -> dict[str, Any]:
    """Measure the costs above; seconds of wall time per run and their ratios. ``repeats``,
    ``batch_repeats``, ``same_state_repeats``, ``rollout_repeats`` and ``startup_runs``:
    interleaved rounds of the single-process, the batch, the same-state, the rollout and the
    start-up measures (no such section for 0)."""
    from upes_twin.tools import bench_loop

    scn, path = load_scenario(BENCH_SCENARIO)
    scn = scn.model_copy(update={"duration_s": duration_s})
    twin = Twin(seed=scn.seed)
    m, d = twin.model, twin.data
    steps = round(duration_s / m.opt.timestep)

    def bare_loop() -> None:
        twin.reset()
        for _ in range(steps):
            mujoco.mj_step(m, d)

    def bare_nstep() -> None:
        twin.reset()
        mujoco.mj_step(m, d, nstep=steps)

    results: dict[str, Any] = {
        "scenario": scn.name,
        "simulated_s": duration_s,
        "physics_steps": steps,
        "repeats": repeats,
    }
    from upes_twin.viewer import run_recorded

    physical = with_overrides(scenario_params(scn, path), {"regulator.model": "physical"})

    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "bench.rrd"  # rewritten by each repeat, as a repeated --save would be
        fns = {
            "bare_loop_s": bare_loop,
            "bare_nstep_s": bare_nstep,
            "twin_s": lambda: run(scn, path),
            "twin_physical_s": lambda: run(scn, path, params=physical),
            "twin_rrd_s": lambda: run_recorded(scn, path, rrd),
        }
        best, single_load = _machine_load(lambda: _best_interleaved(fns, repeats))
    results.update(best)
    results["twin_over_bare_loop"] = results["twin_s"] / results["bare_loop_s"]
    results["twin_over_bare_nstep"] = results["twin_s"] / results["bare_nstep_s"]
    results["rrd_over_twin"] = results["twin_rrd_s"] / results["twin_s"]
    results["physical_over_bare_loop"] = results["twin_physical_s"] / results["bare_loop_s"]

    max_processes = max_processes or os.cpu_count() or 1
    jobs = [Job(scn.model_dump(), str(path), seed=s) for s in range(8 * max_processes)]
    pools = {  # worker pools of each size, start-up included
        procs: partial(run_many, jobs, procs, progress=False, in_process=False)
        for procs in range(1, max_processes + 1)
    }
    batch, batch_load = _machine_load(lambda: _best_interleaved(pools, batch_repeats))
    results["batch_repeats"] = batch_repeats
    results["batch_runs"] = len(jobs)
    results["batch_s"] = batch
    results["batch_speedup"] = {p: batch[1] / s for p, s in batch.items()}
    results["machine_load"] = {"single_process": single_load, "batch": batch_load}
    results["same_state"] = (
        [
            bench_loop.same_state(name, same_state_repeats)
            for name in bench_loop.SAME_STATE_SCENARIOS
        ]
        if same_state_repeats > 0
        else None
    )
    results["span_cost"] = (
        bench_loop.span_cost(repeats=same_state_repeats) if same_state_repeats > 0 else None
    )
    results["rollout"] = (
        bench_loop.batch_against_rollout(repeats=rollout_repeats) if rollout_repeats > 0 else None
    )
    results["startup"] = startup(startup_runs) if startup_runs > 0 else None
    results["controller_update_s"] = controller_updates()
    return results


def bench_table(r: dict[str, Any]) -> str:
    """The measurements as text, with the project's targets beside them (docs/performance.md)."""
    sim = r["simulated_s"]
    rows = [
        ["MuJoCo bare, mj_step per step", r["bare_loop_s"], 1e3 * r["bare_loop_s"] / sim, "", ""],
        [
            "MuJoCo bare, one mj_step(nstep)",
            r["bare_nstep_s"],
            1e3 * r["bare_nstep_s"] / sim,
            "",
            "",
        ],
        [
            "twin closed loop",
            r["twin_s"],
            1e3 * r["twin_s"] / sim,
            f"{r['twin_over_bare_loop']:.2f}x loop, {r['twin_over_bare_nstep']:.2f}x nstep",
            "<= 2x bare",
        ],
        *(
            [
                [
                    "twin, regulator.model = physical",
                    r["twin_physical_s"],
                    1e3 * r["twin_physical_s"] / sim,
                    f"{r['physical_over_bare_loop']:.2f}x loop",
                    "<= 2x bare",
                ]
            ]
            if "twin_physical_s" in r
            else []
        ),
        [
            "twin + .rrd recording",
            r["twin_rrd_s"],
            1e3 * r["twin_rrd_s"] / sim,
            f"{r['rrd_over_twin']:.2f}x twin",
            "<= 1.3x twin",
        ],
    ]
    for procs, secs in r["batch_s"].items():
        rows.append(
            [
                f"batch of {r['batch_runs']} runs, {procs} process(es)",
                secs,
                1e3 * secs / (sim * r["batch_runs"]),
                f"{r['batch_speedup'][procs]:.2f}x speed-up",
                ">= 1.8x on 2" if procs == 2 else "",
            ]
        )
    head = (
        f"{r['scenario']}: {sim:g} s simulated, {r['physics_steps']} physics steps, "
        f"wall time best of {r['repeats']} interleaved rounds "
        f"(batch: of {r['batch_repeats']})"
    )
    lines = [head, table(["what", "wall [s]", "wall per sim s [ms]", "ratio", "target"], rows)]
    for group, load in r["machine_load"].items():
        if load is None:
            continue
        lines.append(
            f"{group.replace('_', '-')} rounds: other processes used {load['other_cores']:.2f} "
            f"cores, the hypervisor stole {load['stolen_cores']:.2f}"
        )
        if load["other_cores"] + load["stolen_cores"] > BUSY_MACHINE_CORES:
            lines.append("  a busy machine: the ratios above may be inflated; run it again")
    if r.get("same_state"):
        lines.append(same_state_table(r["same_state"]))
    if r.get("span_cost"):
        c = r["span_cost"]
        lines.append(
            f"a compiled span's own cost: {c['scenario']} cut into {c['cuts']} more spans took "
            f"{c['cut_s']:.3f} s against {c['uncut_s']:.3f} s, {1e3 * c['per_span_s']:.2f} ms a "
            f"span (best of {c['repeats']} interleaved rounds)"
        )
    if r.get("rollout"):
        lines.append(rollout_table(r["rollout"]))
    if r.get("startup"):
        lines.append(startup_table(r["startup"]))
    if r.get("controller_update_s"):
        rows = [
            [name, 1e6 * secs, f"<= {1e6 * UPDATE_TARGET_S:g}"]
            for name, secs in r["controller_update_s"].items()
        ]
        lines.append("controllers: one update() call, best of 3 x 20000")
        lines.append(table(["controller", "update [us]", "target [us]"], rows))
    return "\n".join(lines)


#: The closed loop's target against bare stepping of its own states, and the batch's against the
#: rollout ceiling (docs/performance.md).
SAME_STATE_TARGET = 1.1
ROLLOUT_TARGET = 1.2


def _ratios(spread: dict[str, float]) -> str:
    return f"{spread['min']:.2f} / {spread['median']:.2f} / {spread['max']:.2f}"


def same_state_table(rows: list[dict[str, Any]]) -> str:
    """The loop against bare stepping of the run's own states, and the budget per sample."""
    out = [
        [
            r["scenario"],
            "yes" if r["same_state"] else "NO",
            _ratios(r["loop_over_bare"]),
            _ratios(r["python_over_bare"]),
            f"<= {SAME_STATE_TARGET:g}x",
        ]
        for r in rows
    ]
    pieces = ("physics", "drive_train", "supervisor", "controllers", "rest", "loop")
    budget = [[r["scenario"], *(r["budget_us"].get(p, 0.0) for p in pieces)] for r in rows]
    n = len(rows[0]["loop_s"])
    return "\n".join(
        [
            f"the loop in its own states: run() / bare mj_step of the run's recorded states, "
            f"min / median / max of {n} interleaved rounds",
            table(
                ["scenario", "same final qpos", "compiled span", "per-sample path", "target"], out
            ),
            "per sample [us]: physics (the bare replay), the pieces alone, the rest of run()",
            table(["scenario", *pieces], budget),
        ]
    )


def rollout_table(r: dict[str, Any]) -> str:
    """The batch against MuJoCo's rollout of the same simulated time."""
    rows = [
        [
            f"batch of {r['runs']} x {r['simulated_s']:g} s, {r['processes']} processes",
            min(r["batch_s"]),
            _ratios(r["batch_over_rollout"]),
            f"<= {ROLLOUT_TARGET:g}x",
        ],
        [f"rollout.Rollout(nthread={r['processes']}), open loop", min(r["rollout_s"]), "", ""],
    ]
    return "\n".join(
        [
            f"batch against the rollout ceiling, {len(r['batch_s'])} interleaved rounds",
            table(["what", "wall best [s]", "ratio min / median / max", "target"], rows),
        ]
    )


def startup_table(s: dict[str, Any]) -> str:
    """The start-up section as text."""
    rows = []
    for name, m in s["processes"].items():
        if name in STARTUP_COMMANDS:
            what = "upes-twin " + " ".join(STARTUP_COMMANDS[name][0])
            ratio = f"{m['wall_ratio']:.2f}x, {m['cpu_ratio']:.2f}x"
            target = STARTUP_COMMANDS[name][1]
        else:
            what, ratio, target = s["yardstick"], "", None
        rows.append(
            [
                what,
                m["wall_best_s"],
                m["wall_median_s"],
                m["cpu_median_s"],
                ratio,
                f"<= {target:g}x" if target else "",
            ]
        )
    cols = ["command", "wall best [s]", "wall median [s]", "cpu median [s]", "ratio wall, cpu"]
    return "\n".join(
        [
            f"start-up: whole processes, {s['runs']} interleaved rounds, bytecode cached",
            table([*cols, "target"], rows),
        ]
    )
