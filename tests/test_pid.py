"""Table 7's PID in NI LabVIEW's convention, its anti-windup, and Kikuuwe's PSMC built on it."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from numpy.testing import assert_allclose
from plant import jump, quintic, simulate
from upes_twin_controllers.pid import TABLE7, Pid, labview_to_parallel

from upes_twin.control.controller import create

DT_S = 0.005
KINDS = ("shoulder", "elbow")


@functools.cache
def run(name: str, kind: str, scenario: str, overrides: tuple = ()) -> dict:
    """'ramp': Eq. 38 to 260 N (15 s); 'jump': Eq. 39 (20 s); noise-free nominal plant."""
    ctrl = create(name, kind, DT_S, dict(overrides))
    if scenario == "ramp":
        return simulate(ctrl, quintic(260.0, 10.0), 15.0)
    return simulate(ctrl, jump(), 20.0)


def undershoot_after_jump(r: dict) -> float:
    """How far the force falls below 100 N after the 260 -> 100 N jump [N]."""
    return float(100.0 - r["force"][r["t"] >= 10.0].min())


def test_labview_reading_of_table7():
    """Kc = 0.0123 V/N, Ti = 0.0019 min = 0.114 s, Td = 0.0001 min = 6 ms (shoulder)."""
    p = create("pid", "shoulder", DT_S).params
    assert_allclose(Pid.gains(p), (0.0123, 0.0123 / 0.114, 0.0123 * 0.006), rtol=1e-12)
    assert_allclose(labview_to_parallel(0.0104, 0.002, 0.001), (0.0104, 0.0104 / 0.12, 6.24e-4))
    par = create("pid", "elbow", DT_S, {"form": "parallel"}).params
    assert Pid.gains(par) == (0.0104, 0.002, 0.001)


def test_matches_ni_algorithm_by_hand():
    """u_k = Kc e_k + (Kc/Ti) Σ (e_i + e_{i-1})/2 Δt - Kc Td (y_k - y_{k-1})/Δt, Ti, Td in s."""
    ctrl = create("pid", "elbow", DT_S)
    kp, ki, kd = Pid.gains(ctrl.params)
    ys = [10.0, 12.0, 15.0]
    xd = 50.0
    ui = 0.0
    y_prev, e_prev = ys[0], xd - ys[0]
    for k, y in enumerate(ys):
        e = xd - y
        ui += ki * DT_S * (e + e_prev) / 2
        expected = kp * e + ui - kd * (y - y_prev) / DT_S
        assert_allclose(ctrl.update(k * DT_S, y, xd, 0.0, 0.0), expected, rtol=1e-12)
        y_prev, e_prev = y, e


@pytest.mark.parametrize("kind", KINDS)
def test_labview_form_tracks_the_260N_ramp(kind):
    """Max |xd - F| < 15 N on the nominal plant (measured 5.5 N shoulder, 6.9 N elbow)."""
    r = run("pid", kind, "ramp")
    assert np.abs(r["xd"] - r["force"]).max() < 15.0


@pytest.mark.parametrize("kind", KINDS)
def test_parallel_reading_tracks_far_worse(kind):
    """Read as parallel gains Table 7 lags the ramp by > 50 N (measured 98 N / 103 N): its
    integral gain 0.0019 V/(N s) is ~57x too small. Why the LabVIEW reading is the right one."""
    r = run("pid", kind, "ramp", (("form", "parallel"),))
    assert np.abs(r["xd"] - r["force"]).max() > 50.0


@pytest.mark.parametrize("kind", KINDS)
def test_overshoots_after_jump_more_than_ipsmc_leso(kind):
    """After 260 -> 100 N the PID undershoots 100 N by far more than IPSMC-LESO (Figs. 14-15).

    Measured: PID 46.6 / 45.1 N, IPSMC-LESO 15.7 / 7.6 N (shoulder / elbow)."""
    pid = undershoot_after_jump(run("pid", kind, "jump"))
    ipsmc = undershoot_after_jump(run("ipsmc_leso", kind, "jump"))
    assert pid > 30.0
    assert pid > 2.5 * ipsmc


def saturating_reference(t: float) -> tuple[float, float, float]:
    """3000 N (far beyond the 822 N the plant gives at 10 V) for 2 s, then 800 N."""
    return (3000.0, 0.0, 0.0) if t < 2.0 else (800.0, 0.0, 0.0)


def parallel_table7(kind: str) -> dict:
    """Table 7 in the LabVIEW reading converted to parallel gains: the same controller, run
    through ``form = "parallel"`` (Table 7 read raw as parallel gains never saturates for long)."""
    kp, ki, kd = labview_to_parallel(*TABLE7[kind])
    return {"kc": kp, "ti": ki, "td": kd, "form": "parallel"}


def pid_overrides(form: str, kind: str) -> dict:
    """Overrides for the PID in ``form`` ("labview" or "parallel") for ``kind``."""
    return parallel_table7(kind) if form == "parallel" else {}


@pytest.mark.parametrize(
    ("name", "form"), [("pid", "labview"), ("pid", "parallel"), ("psmc", ""), ("adrc", "")]
)
@pytest.mark.parametrize("kind", KINDS)
def test_leaves_saturation_within_200ms_of_error_sign_change(name, form, kind):
    """Anti-windup: after 2 s at 10 V the output drops below 10 V within 0.2 s of the error
    changing sign (measured: PID both forms, PSMC on the first sample, ADRC 70 ms shoulder).
    Without it the PID's integral would hold Ki ∫e dt ≈ 510 V (shoulder), 410 V (elbow) and stay
    at 10 V for seconds."""
    ctrl = create(name, kind, DT_S, pid_overrides(form, kind) if name == "pid" else {})
    r = simulate(ctrl, saturating_reference, 4.0)
    t, u, e = r["t"], r["u"], r["xd"] - r["y"]
    assert np.all(u[(t >= 0.5) & (t < 2.0)] == 10.0)
    k0 = int(np.argmax((t >= 2.0) & (e < 0)))
    assert e[k0] < 0 and t[k0] < 2.1
    k1 = k0 + int(np.argmax(u[k0:] < 10.0 - 1e-6))
    assert t[k1] - t[k0] <= 0.2
    if name == "pid":
        ki = Pid.gains(ctrl.params)[1]
        assert ki * np.sum(e[t < 2.0]) * DT_S > 100.0  # what a plain integrator would hold [V]


@pytest.mark.parametrize("form", ["labview", "parallel"])
@pytest.mark.parametrize("kind", KINDS)
def test_integral_stays_in_output_range(form, kind):
    """Under 2 s of saturation at 10 V and through the 260 -> 100 N jump the integral term stays
    within 0-10 V and P + I within 0-10 V (NI PID.vi's rule) at every sample. The former reset
    (I = limit - P - D) took it to -26.9 V (shoulder) under saturation."""
    for ref, duration in ((saturating_reference, 4.0), (jump(), 20.0)):
        ctrl = create("pid", kind, DT_S, pid_overrides(form, kind))
        sig = simulate(ctrl, ref, duration)["signals"]
        p, i = sig[:, 1], sig[:, 2]
        assert np.all((i >= 0.0) & (i <= 10.0))
        in_range = (p + i >= -1e-12) & (p + i <= 10.0 + 1e-12)
        assert np.all(in_range | (i == 0.0) | (i == 10.0))  # I at a bound only if P alone is out


@pytest.mark.parametrize("form", ["labview", "parallel"])
@pytest.mark.parametrize("kind", KINDS)
def test_derivative_spike_does_not_charge_the_integral(form, kind):
    """One measurement sample 150 N high (a glitch) drives D far below 0 V (elbow: -18.7 V):
    the integral term is sample for sample the one of the same PID without D (Td = 0), and stays
    within 0-10 V. The former reset wrote -P - D into it (elbow: +20.2 V)."""
    ys = [90.0] * 60 + [240.0] + [90.0] * 20
    runs = []
    for overrides in (pid_overrides(form, kind), {**pid_overrides(form, kind), "td": 0.0}):
        ctrl = create("pid", kind, DT_S, overrides)
        samples = []
        for k, y in enumerate(ys):
            u = ctrl.update(k * DT_S, y, 100.0, 0.0, 0.0)
            samples.append((u, ctrl.signals()[2]))
        runs.append(np.array(samples))
    (u_pid, i_pid), (_, i_pi) = runs[0].T, runs[1].T
    assert u_pid[60] == 0.0  # the spike saturates the output low
    assert_allclose(i_pid, i_pi, rtol=0, atol=1e-12)
    assert np.all((i_pid >= 0.0) & (i_pid <= 10.0))


@pytest.mark.parametrize("kind", KINDS)
def test_psmc_is_the_pid_while_unsaturated(kind):
    """Along the ramp the proxy rides pd and PSMC (K, B, L from Table 7) is Table 7's PID:
    the forces agree within 0.2 N."""
    a = run("psmc", kind, "ramp")
    b = run("pid", kind, "ramp")
    assert np.abs(a["force"] - b["force"]).max() < 0.2


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("h", [0.1, 0.5])
def test_psmc_solves_its_inclusion(kind, h):
    """f_k = clamp(f*_k, 0, F_max) with sign(s_k) consistent: s = 0 unsaturated, s <= 0 at 0 V,
    s >= 0 at F_max, where s_k = pd - p_k + H (ṗd - (p_k - p_{k-1})/T); and the proxy never
    passes below the new target after the jump."""
    r = run("psmc", kind, "jump", (("H", h),))
    ref = jump()
    p_prev = r["signals"][0, 0]
    n_low = 0
    for k in range(1, len(r["t"])):
        xd, vd, _ = ref(r["t"][k])
        p, f, _ = r["signals"][k]
        s = xd - p + h * (vd - (p - p_prev) / DT_S)
        if 0.0 < f < 10.0:
            assert abs(s) < 1e-6 * (abs(xd) + 1.0)
        elif f == 0.0:
            n_low += 1
            assert s <= 1e-6 * (abs(xd) + 1.0)
        else:
            assert s >= -1e-6 * (abs(xd) + 1.0)
        p_prev = p
    if h == 0.1:
        assert n_low > 20  # the lower bound is reached after the jump
    proxy = r["signals"][r["t"] >= 10.0, 0]
    assert proxy.min() >= 100.0 - 1e-6


@pytest.mark.parametrize("kind", KINDS)
def test_psmc_default_halves_the_pid_undershoot(kind):
    """H = 0.5 s: undershoot after the jump 24 / 12 N vs the PID's 47 / 45 N (shoulder / elbow)."""
    assert undershoot_after_jump(run("psmc", kind, "jump")) < 0.6 * undershoot_after_jump(
        run("pid", kind, "jump")
    )
