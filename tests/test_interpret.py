"""The kernels' Python forms (``jit.interpret``, which a short ``upes-twin run`` takes) give the
same runs as numba's machine code, bit for bit.

Every bundled scenario (a sweep at its first case) runs at its full duration in a process whose
kernels are interpreted, and here with numba (the compiled span where it applies): observations,
voltages, desired forces, the supervisor's states, the controllers' signals, the metrics and the
safety report must be equal exactly.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from upes_twin.sim.scenario import bundled, expand_sweep, load_scenario
from upes_twin.sim.simulation import run

ARRAYS = ("observation", "voltage", "desired", "safety_state")

#: ``OUT ARRAYS [NAME ...]``: runs every bundled scenario (or those named) with interpreted
#: kernels into OUT/<name>.npz (the result's ARRAYS, comma-separated, and signals) and
#: OUT/<name>.json; prints whether numba was imported and whether the kernels are interpreted.
_INTERPRETED = """
import json, sys
import numpy as np
from upes_twin.plant import jit
jit.interpret()
from upes_twin.sim.scenario import bundled, expand_sweep, load_scenario
from upes_twin.sim.simulation import run
out, arrays_named, names = sys.argv[1], sys.argv[2].split(","), sys.argv[3:] or sorted(bundled())
for name in names:
    scn, path = load_scenario(name)
    res = run(next(iter(expand_sweep(scn))), path)
    arrays = {k: getattr(res, k) for k in arrays_named}
    arrays.update({"signal_" + j: s for j, s in res.signals.items()})
    np.savez(f"{out}/{name}.npz", **arrays)
    with open(f"{out}/{name}.json", "w") as f:
        json.dump({"metrics": res.metrics, "safety": res.safety}, f)
print("numba" in sys.modules, jit.interpreting())
"""


def interpreted(tmp_path, *names: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-c", _INTERPRETED, str(tmp_path), ",".join(ARRAYS), *names],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["False", "True"]  # numba never imported


def assert_same(tmp_path, name: str) -> None:
    scn, path = load_scenario(name)
    res = run(next(iter(expand_sweep(scn))), path)
    saved = np.load(tmp_path / f"{name}.npz")
    for key in ARRAYS:
        assert np.array_equal(getattr(res, key), saved[key], equal_nan=True), (name, key)
    assert sorted(k for k in saved.files if k.startswith("signal_")) == sorted(
        "signal_" + j for j in res.signals
    )
    for joint, signals in res.signals.items():
        assert np.array_equal(signals, saved["signal_" + joint], equal_nan=True), (name, joint)
    kept = json.loads((tmp_path / f"{name}.json").read_text())
    assert kept == json.loads(json.dumps({"metrics": res.metrics, "safety": res.safety}))


@pytest.mark.slow
def test_every_bundled_scenario_interpreted_is_the_compiled_run(tmp_path):
    interpreted(tmp_path)
    for name in sorted(bundled()):
        assert_same(tmp_path, name)


def test_a_short_run_interpreted_is_the_compiled_run(tmp_path):
    interpreted(tmp_path, "load4kg_elbow_140")
    assert_same(tmp_path, "load4kg_elbow_140")


def test_compiling_after_interpreting_takes_the_compiled_span():
    """A process that interpreted its kernels compiles them when machine code is asked for; the
    names go over to numba's dispatchers and the next run takes the compiled span, with the
    same numbers."""
    code = """
import numpy as np
from unittest import mock
from upes_twin.plant import drivetrain, jit
jit.interpret()
from upes_twin.sim.scenario import load_scenario
from upes_twin.sim.simulation import run
from upes_twin.sim.span import Span
scn, path = load_scenario("noload_elbow_260")
scn = scn.model_copy(update={"duration_s": 1.0})
first = run(scn, path)
plain = type(drivetrain.before_physics).__name__
jit.dispatcher(drivetrain.before_physics)
with mock.patch.object(Span, "run", autospec=True, side_effect=Span.run) as spans:
    second = run(scn, path)
print(plain, type(drivetrain.before_physics).__name__, jit.interpreting(), spans.called,
      np.array_equal(first.observation, second.observation))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["function", "CPUDispatcher", "False", "True", "True"]
