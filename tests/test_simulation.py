"""Closed-loop runs: a third-party controller plugin, recording-free determinism, disturbances."""

import numpy as np
import pytest

from upes_twin.joints import JOINTS
from upes_twin.params import with_overrides
from upes_twin.sim.scenario import load_scenario, parse_scenario, scenario_params
from upes_twin.sim.simulation import run

SHORT = {
    "name": "short",
    "duration_s": 3.0,
    "joint": [{"name": "left_elbow", "trajectory": [{"kind": "quintic", "tf": 2.0, "to": 80.0}]}],
}


def test_a_third_party_plugin_runs_a_scenario(third_party_plugin):
    scn = parse_scenario({**SHORT, "controller": third_party_plugin})
    res = run(scn)
    assert res.controllers == {"left_elbow": third_party_plugin}
    u = res.voltage[:, JOINTS.index("left_elbow")]
    assert np.all((u >= 0) & (u <= 10)) and np.ptp(u) > 0  # it acted
    assert res.metrics["left_elbow"]["max_abs_error_N"] > 0


def test_same_seed_same_numbers_other_seed_other_noise():
    scn = parse_scenario(SHORT)
    a, b, c = run(scn, seed=4), run(scn, seed=4), run(scn, seed=5)
    assert np.array_equal(a.observation, b.observation) and a.metrics == b.metrics
    assert not np.array_equal(a.observation, c.observation)


def test_on_chunk_starts_before_the_first_step_and_covers_every_sample_once():
    """The first callback (0, 0) comes with the model and no sample yet; then contiguous ranges
    of chunk_s, each called once its samples are in the result."""
    calls = []

    def on_chunk(result, k0, k1):
        calls.append((k0, k1))
        assert result.plant is not None

    res = run(parse_scenario(SHORT), on_chunk=on_chunk, chunk_s=0.5)
    n = len(res.t)
    assert calls[0] == (0, 0)
    ranges = calls[1:]
    assert ranges[0][0] == 0 and ranges[-1][1] == n
    assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:], strict=False))
    assert all(k1 - k0 == 100 for k0, k1 in ranges[:-1])  # 0.5 s at 200 Hz


def test_undriven_joints_get_no_voltage_and_stay_empty():
    res = run(parse_scenario(SHORT))
    for j, name in enumerate(JOINTS):
        if name != "left_elbow":
            assert np.all(res.voltage[:, j] == 0.0)
            assert np.all(res.series("cable_tension_N")[:, j] == 0.0)


def test_a_torque_disturbance_moves_the_joint_and_is_rejected():
    bump = {
        "kind": "torque",
        "joint": "left_elbow",
        "t0": 2.5,
        "duration_s": 0.2,
        "torque_Nm": -10.0,
    }
    calm = run(parse_scenario(SHORT))
    hit = run(parse_scenario({**SHORT, "disturbance": [bump]}))
    j = JOINTS.index("left_elbow")
    k = np.searchsorted(hit.t, 2.7)
    angle_drop = calm.series("joint_angle_rad")[k, j] - hit.series("joint_angle_rad")[k, j]
    assert np.degrees(angle_drop) > 2.0  # 10 N m against ~30 N m/rad of wearer stiffness
    assert (
        hit.metrics["left_elbow"]["max_abs_error_N"] > calm.metrics["left_elbow"]["max_abs_error_N"]
    )


def test_paper_ramp_is_tracked_with_the_published_gains():
    """Table 4 cell, shoulder 140 N: within a factor 3 of the paper's 2.45 N and 0.71 N."""
    scn, path = load_scenario("noload_shoulder_140")
    m = run(scn, path).metrics["left_shoulder"]
    assert 2.45 / 3 <= m["max_abs_error_N"] <= 2.45 * 3
    assert 0.71 / 3 <= m["rmse_N"] <= 0.71 * 3


@pytest.mark.parametrize("name", ["jump_shoulder_ipsmc_leso", "jump_elbow_ipsmc_leso"])
def test_ipsmc_leso_overshoots_less_than_pid_after_the_jump(name):
    """Sec. 5.2: after the 260 -> 100 N jump IPSMC-LESO overshoots less than the PID."""
    scn, path = load_scenario(name)
    ips = run(scn, path).metrics[scn.joint[0].name]
    pid = run(scn, path, controller="pid").metrics[scn.joint[0].name]
    assert ips["overshoot_N"] < pid["overshoot_N"]


def test_calibration_regulator_bandwidth_is_what_makes_table_3_work():
    """docs/modeling.md, Units of the controller state, on the full twin: wn = 3.5 rad/s
    (b = wn^2 dF/du ~ b0 = 1000) tracks the 260 N ramp within a few N; wn = 20 rad/s with the
    same Table 3 gains fails badly."""
    scn, path = load_scenario("noload_shoulder_260")
    scn = scn.model_copy(update={"duration_s": 12.0})
    good = run(scn, path).metrics["left_shoulder"]["max_abs_error_N"]
    fast = scenario_params(scn, path)
    fast = with_overrides(fast, {"regulator.omega_n_rad_s": 20.0})
    bad = run(scn, path, params=fast).metrics["left_shoulder"]["max_abs_error_N"]
    assert good < 5.0 and bad > 30.0


def test_calibration_table_7_is_a_labview_pid():
    """Table 7's gains track the ramp in the LabVIEW convention (Ti, Td in minutes) and not as
    plain parallel gains on the same twin."""
    scn, path = load_scenario("noload_elbow_260")
    scn = scn.model_copy(update={"duration_s": 12.0})
    labview = run(scn, path, controller="pid").metrics["left_elbow"]["max_abs_error_N"]
    data = scn.model_dump()
    data["joint"][0]["gains"] = {"form": "parallel"}
    parallel = run(parse_scenario(data), path, controller="pid").metrics["left_elbow"]
    assert labview < 20.0 and parallel["max_abs_error_N"] > 50.0


def test_assist_modes_switched_by_scripted_gestures_reach_the_presets_without_steps():
    from upes_twin.control.modes import PRESETS

    scn, path = load_scenario("assist_modes_scripted")
    res = run(scn, path)
    xd = res.desired[:, :, 0]
    at = {t: xd[np.searchsorted(res.t, t)] for t in (12.0, 24.0, 36.0, 49.0)}
    np.testing.assert_allclose(at[12.0], PRESETS["medium"], atol=1e-6)  # wave_out at 1 s
    np.testing.assert_allclose(at[24.0], PRESETS["heavy"], atol=1e-6)  # fist at 13 s
    np.testing.assert_allclose(at[36.0], PRESETS["overhead"], atol=1e-6)  # pinch at 25 s
    np.testing.assert_allclose(at[49.0], PRESETS["off"], atol=1e-6)  # fingers_spread at 37 s
    # Each change follows Eq. 38 (tf = 10 s): no sample moves more than its peak rate allows.
    assert np.abs(np.diff(xd, axis=0)).max() <= 1.875 * 260 / 10 * 0.005 + 1e-9
    for joint in JOINTS:
        assert res.metrics[joint]["max_abs_error_N"] < 10.0


def test_a_scenario_needs_a_trajectory_or_assist_modes_not_both():
    from upes_twin.errors import ConfigError

    base = {"name": "x", "joint": [{"name": "left_elbow"}]}
    with pytest.raises(ConfigError, match="give a trajectory, or \\[assist_modes\\]"):
        parse_scenario(base)
    with pytest.raises(ConfigError, match="not both or neither"):
        parse_scenario(
            {
                **base,
                "assist_modes": {},
                "joint": [{"name": "left_elbow", "trajectory": [{"kind": "step", "to": 5.0}]}],
            }
        )


@pytest.mark.parametrize(
    ("assist_modes", "message"),
    [
        ({"intent": "nope"}, "x: assist_modes.intent: unknown intent source 'nope'; installed: "),
        (
            {"intent_params": {"gesture_modes": {"fist": "turbo"}}},
            "gesture_modes.fist: unknown mode 'turbo'; allowed: off, light",
        ),
        ({"modes": {"initial_mode": "turbo"}}, "x: assist_modes.modes.*turbo"),
    ],
)
def test_a_wrong_assist_mode_setup_fails_when_the_scenario_loads(assist_modes, message):
    from upes_twin.errors import ConfigError

    data = {"name": "x", "duration_s": 1.0, "joint": [{"name": "left_elbow"}]}
    with pytest.raises(ConfigError, match=message):
        parse_scenario({**data, "assist_modes": assist_modes})
