"""Every bundled scenario runs, shortened, and stays physical; every intent source gives valid
mode requests. Parametrized over ``upes_twin.sim.scenario.bundled()`` and the intent-source
registry, so a new scenario file or source is covered without new test code."""

from __future__ import annotations

import math

import numpy as np
import pytest

from upes_twin.control import intent
from upes_twin.control.controller import VOLTAGE_MAX_V, VOLTAGE_MIN_V
from upes_twin.control.modes import ModeParams
from upes_twin.sim.scenario import bundled, expand_sweep, load_scenario
from upes_twin.sim.simulation import run

#: Simulated time of each shortened run [s].
SHORT_S = 1.0


@pytest.mark.parametrize("name", sorted(bundled()))
def test_bundled_scenario_runs_and_stays_physical(name):
    scn, path = load_scenario(name)
    runs = list(expand_sweep(scn))
    for case in {runs[0].name: runs[0], runs[-1].name: runs[-1]}.values():  # a sweep's two ends
        res = run(case.model_copy(update={"duration_s": SHORT_S}), path)
        cell = res.params.load_cell
        # The chain reads -range..+range of the ADC: +-980.7 N with the paper's 0-10 V amplifier
        # on the myRIO's +-10 V input (Table 2).
        span_n = cell.rated_capacity_n * cell.adc_range_v / cell.amplifier_full_scale_v
        measured = res.series("measured_force_N")
        tension = res.series("cable_tension_N")
        assert len(res.t) == round(SHORT_S / (res.t[1] - res.t[0])) + 1
        assert np.all(np.isfinite(res.observation)) and np.all(np.isfinite(res.voltage))
        assert np.all(np.abs(measured) <= span_n)
        # The load cell reads the cable tension within its error budget: the residual offset,
        # 6 sigma of the noise (5 mV rms = 0.49 N) and one ADC step (0.48 N).
        n_per_v = cell.rated_capacity_n / cell.amplifier_full_scale_v
        lsb_v = 2 * cell.adc_range_v / 2**cell.adc_bits
        budget = cell.residual_offset_max_n + (6 * cell.noise_rms_v + lsb_v) * n_per_v
        assert np.abs(measured - tension).max() <= budget
        assert tension.min() >= 0.0  # a cable pulls, never pushes
        assert np.all((res.voltage >= VOLTAGE_MIN_V) & (res.voltage <= VOLTAGE_MAX_V))
        pressure = res.series("pressure_bar")
        assert pressure.min() >= 0.0
        assert pressure.max() <= res.params.regulator.max_pressure_bar + 1e-9
        assert set(res.metrics) == set(res.driven)
        for joint, values in res.metrics.items():
            assert values, joint
            assert all(math.isfinite(v) for v in values.values()), (joint, values)


#: Gestures over a 3 s run: medium, heavy, then off.
EVENTS = [[0.2, "wave_out"], [1.2, "fist"], [2.2, "fingers_spread"]]


def _requests(name: str, seed: int) -> list[str | None]:
    fields = intent.source_class(name).Params.model_fields
    values = {"events": EVENTS} if "events" in fields else {}
    source = intent.create(name, values, np.random.default_rng(seed))
    return [source.update(k * 0.005) for k in range(601)]  # 200 Hz, 3 s


@pytest.mark.parametrize("name", intent.available())
def test_intent_source_requests_known_modes_reproducibly(name):
    requests = _requests(name, seed=3)
    presets = ModeParams().presets
    asked = [r for r in requests if r is not None]
    assert asked, f"{name}: no mode requested for three gestures"
    assert set(asked) <= set(presets), asked
    assert _requests(name, seed=3) == requests  # same seed, same requests
