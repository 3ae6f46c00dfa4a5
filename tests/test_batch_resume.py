"""`batch` streams each finished run to DIR/results.jsonl; `batch --resume DIR` finishes the rest,
and its summary equals an uninterrupted batch's."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from upes_twin.batch.engine import run_key
from upes_twin.sim.scenario import expand_sweep, parse_scenario

BASE = (
    'name = "{name}"\nduration_s = 1.0\n[[joint]]\nname = "left_elbow"\n'
    'trajectory = [{{kind = "quintic", tf = 1.0, to = 50.0}}]\n[sweep]\n{sweep}\n'
)


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "upes_twin.cli.main", *args, "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )


def sweeps(tmp_path):
    a = tmp_path / "a.toml"
    a.write_text(BASE.format(name="a", sweep='seed = [1, 2, 3]\n"load.mass_kg" = [0.0, 1.5]'))
    b = tmp_path / "b.toml"
    b.write_text(BASE.format(name="b", sweep='"joint.left_elbow.gains.lam" = [10.0, 14.0]'))
    return a, b


def summary(out) -> list[dict]:
    rows = json.loads((out / "summary.json").read_text())
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def keys(out) -> list[str]:
    return [json.loads(line)["key"] for line in (out / "results.jsonl").read_text().splitlines()]


@pytest.mark.slow
def test_resume_after_a_cut_finishes_the_rest_and_matches_a_clean_batch(tmp_path):
    a, b = sweeps(tmp_path)
    clean = tmp_path / "clean"
    proc = cli("batch", str(a), str(b), "--out", str(clean))
    assert proc.returncode == 0, proc.stderr
    lines = (clean / "results.jsonl").read_bytes().splitlines(keepends=True)
    assert len(lines) == 8  # one line per finished run

    # A batch killed while writing its fourth line: three whole lines and half of one.
    cut = tmp_path / "cut"
    cut.mkdir()
    shutil.copy(clean / "batch.json", cut)
    (cut / "results.jsonl").write_bytes(b"".join(lines[:3]) + lines[3][:40])
    proc = cli("batch", "--resume", str(cut))  # the scenarios from its batch.json
    assert proc.returncode == 0, proc.stderr
    assert "8 run(s), 3 finished before" in proc.stdout
    assert summary(cut) == summary(clean)
    assert sorted(keys(cut)) == sorted(keys(clean))  # the 5 others ran, once each
    csv_rows = (cut / "results.csv").read_text().splitlines()
    assert len(csv_rows) == 1 + 8  # the header and a row per run, the cut one not twice


@pytest.mark.slow
def test_resume_matches_runs_by_their_parameters_not_their_position(tmp_path):
    a, b = sweeps(tmp_path)
    out = tmp_path / "out"
    assert cli("batch", str(b), "--out", str(out)).returncode == 0
    # The same runs of b now come after a's: none of them runs again.
    proc = cli("batch", str(a), str(b), "--resume", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "8 run(s), 2 finished before" in proc.stdout
    assert len(keys(out)) == len(set(keys(out))) == 8
    assert [r["scenario"] for r in summary(out)][-2:] == ["b[lam=10.0]", "b[lam=14.0]"]


@pytest.mark.slow
def test_a_batch_killed_by_sigkill_keeps_its_finished_runs(tmp_path):
    # 24 runs of 20 s (0.15-0.3 s each): the kill after the second lands well before the last.
    a = tmp_path / "long.toml"
    sweep = "seed = [" + ", ".join(str(s) for s in range(1, 25)) + "]"
    a.write_text(BASE.format(name="long", sweep=sweep).replace("1.0", "20.0"))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "upes_twin.cli.main", "batch", str(a), "--out", str(out)]
        + ["--jobs", "2", "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 300
        path = out / "results.jsonl"
        while not (path.exists() and path.read_bytes().count(b"\n") >= 2):
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    done = keys(out)
    assert 2 <= len(done) < 24
    assert not (out / "summary.json").exists()
    proc = cli("batch", "--resume", str(out))
    assert proc.returncode == 0, proc.stderr
    assert f"24 run(s), {len(done)} finished before" in proc.stdout
    assert keys(out)[: len(done)] == done
    assert len(set(keys(out))) == 24


def test_the_run_key_changes_with_what_the_numbers_depend_on(tmp_path):
    a, _ = sweeps(tmp_path)
    from upes_twin.sim.scenario import load_scenario

    scn, path = load_scenario(str(a))
    runs = list(expand_sweep(scn))
    found = {run_key(r, path) for r in runs}
    assert len(found) == 6  # seed and load mass both count
    first = runs[0]
    assert run_key(first, path) == run_key(parse_scenario(first.model_dump()), path)
    assert run_key(first, path, seed=9) != run_key(first, path)
    assert run_key(first, path, controller="pid") != run_key(first, path)
    data = first.model_dump()
    data["joint"][0]["gains"] = {"lam": 13.0}
    assert run_key(parse_scenario(data), path) != run_key(first, path)


MEASURE = """
import resource, sys
from pathlib import Path
from upes_twin.batch.engine import Outcome, ResultStream, pool_map, write_summary

def fake_run(i):
    m = {"max_abs_error_N": 1.0 + i, "rmse_N": 0.5, "overshoot_N": 2.0, "zero_crossings": 1}
    return Outcome(f"run[{i}]", True, 0.1, {"left_elbow": m}, {"left_elbow": "pid"}, key=str(i))

n, out = int(sys.argv[1]), Path(sys.argv[2])
stream = ResultStream(out)
pool_map(fake_run, range(n), 1, progress=False, collect=False, on_done=stream.add)

class View:
    def __iter__(self):
        return (stream.find(str(i)) for i in range(n))

write_summary(View(), out)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


@pytest.mark.slow
def test_memory_stays_flat_over_a_hundred_thousand_runs(tmp_path):
    peak = {}
    for n in (10_000, 100_000):
        out = tmp_path / str(n)
        out.mkdir()
        proc = subprocess.run(
            [sys.executable, "-c", MEASURE, str(n), str(out)],
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert proc.returncode == 0, proc.stderr
        peak[n] = int(proc.stdout.split()[-1])  # [KiB]
        assert (out / "summary.csv").read_text().count("\n") == 1 + n
        assert (out / "results.jsonl").read_text().count("\n") == n
    # Held per run: a byte offset in a dict (about 0.1 KiB). 90,000 outcomes kept as objects would
    # add about 150 MiB.
    assert peak[100_000] - peak[10_000] < 30_000


def test_a_forked_worker_runs_one_blas_thread():
    """A batch started from Python, where numpy and scipy were loaded with a BLAS thread per
    core: the workers have one each (an idle one spins on the other worker's core)."""
    code = """
import numpy, scipy.linalg
from threadpoolctl import threadpool_info
from upes_twin.batch.engine import pool_map

def most_threads(_):
    return max(lib["num_threads"] for lib in threadpool_info())

print(most_threads(0), pool_map(most_threads, [0, 1], 2, progress=False, in_process=False))
"""
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    parent, workers = proc.stdout.split(" ", 1)
    if int(parent) < 2:
        pytest.skip("one core: BLAS starts one thread anyway")
    assert workers.strip() == "[1, 1]"
