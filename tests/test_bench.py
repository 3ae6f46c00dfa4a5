"""`upes-twin bench`'s account of what else the machine did while it measured."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from upes_twin.sim import bench

BURN = "import time\nt = time.perf_counter()\nwhile time.perf_counter() - t < 5: pass"


@pytest.mark.skipif(bench._cpu_seconds() is None, reason="needs /proc/stat (Linux)")
def test_machine_load_counts_another_process_not_this_one():
    """A process burning a core while the measure sleeps counts as about one core of other work;
    this process's own work (its busy loop) does not."""
    burner = subprocess.Popen([sys.executable, "-c", BURN])
    try:
        time.sleep(0.3)  # the burner has started
        _, load = bench._machine_load(lambda: time.sleep(1.0))
    finally:
        burner.kill()
        burner.wait()
    assert load["other_cores"] > 0.5

    def own_work() -> None:
        t = time.perf_counter()
        while time.perf_counter() - t < 1.0:
            pass

    _, load = bench._machine_load(own_work)
    assert load["other_cores"] < 0.5  # a busy core of its own, not counted


def _result(load: dict | None) -> dict:
    return {
        "scenario": "bilateral_260",
        "simulated_s": 20.0,
        "physics_steps": 20000,
        "repeats": 5,
        "batch_repeats": 3,
        "batch_runs": 16,
        "bare_loop_s": 0.09,
        "bare_nstep_s": 0.086,
        "twin_s": 0.14,
        "twin_rrd_s": 0.17,
        "twin_over_bare_loop": 1.55,
        "twin_over_bare_nstep": 1.63,
        "rrd_over_twin": 1.21,
        "batch_s": {1: 2.4, 2: 1.25},
        "batch_speedup": {1: 1.0, 2: 1.92},
        "machine_load": {"single_process": load, "batch": load},
    }


def test_table_warns_of_a_busy_machine_only():
    quiet = bench.bench_table(_result({"other_cores": 0.02, "stolen_cores": 0.0}))
    assert "other processes used 0.02 cores, the hypervisor stole 0.00" in quiet
    assert "busy machine" not in quiet
    busy = bench.bench_table(_result({"other_cores": 0.05, "stolen_cores": 0.2}))
    assert busy.count("a busy machine: the ratios above may be inflated") == 2
    assert "other processes" not in bench.bench_table(_result(None))
