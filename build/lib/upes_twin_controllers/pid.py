"""PID of Table 7 in the convention of NI LabVIEW's PID.vi (Kc, Ti and Td in minutes), or parallel.

``form = "labview"`` (default) follows the PID algorithm National Instruments documents for its
PID VIs (chapter "PID Algorithms" of the PID Control Toolkit user manuals; wording quoted here from
the LabWindows/CVI PID Control Toolkit User Manual, NI 371685C-01, ch. 2, which describes the same
"fast (positional)" algorithm; in LabVIEW the PID gains cluster of PID.vi holds proportional gain
Kc, integral time Ti and derivative time Td): e = SP - PV, proportional action Kc e, trapezoidal
integration (Kc/Ti) Σ (e_i + e_{i-1})/2 Δt, "partial derivative action" on the process variable
only, -Kc (Td/Δt)(PV_k - PV_{k-1}), to avoid derivative kick, the output limited to its range, and
"The Ti and Td parameters are specified in minutes". The paper ran its controllers in LabVIEW on a
myRIO-1900, so Table 7's Kp, KI, KD are read as Kc [V/N], Ti [min], Td [min]:

    u = Kc [ e + (1/(60 Ti)) ∫ e dt - 60 Td dy/dt ].

``form = "parallel"`` reads the same three numbers as u = Kp e + Ki ∫ e dt - Kd dy/dt with
Kp [V/N], Ki [V/(N s)], Kd [V s/N]. On the nominal test plant (82 N/V, ωn = 3.5 rad/s): the
LabVIEW reading tracks the 260 N quintic within 5.5 N (shoulder) / 6.9 N (elbow) and undershoots
by 48 / 53 N after the 260 -> 100 N jump, as the paper's Figs. 14-15 describe; its closed loop is
lightly damped (poles -0.31 ± 4.63j, -5.05 for the shoulder). The parallel reading is stable on
this plant (poles -2.81 ± 4.04j, -0.079; MODELING.md expected it unstable on the twin) but its
integral, Ki = 0.0019 instead of 0.108 V/(N s), is far too slow: it lags the ramp by about 100 N.
That is why the LabVIEW convention is taken as the right reading (/work/shared/MODELING.md,
"The PID of Table 7").

Anti-windup: integrator clamping. NI's manual says only that the VIs use "an integral sum
correction algorithm that facilitates anti-windup"; an NI forum thread ("Bug in NI PID VI?",
forums.ni.com, 2017) describes its effect as "the accumulated error is set so that the sum of the
integral and proportional action do not exceed the control limits". This module does that: after
each trapezoidal update, if P + I + D leaves 0-10 V the integral term is reset to the value that
puts the output exactly on the limit. The integrator so holds no charge beyond the limit and the
output leaves saturation on the sample the error changes sign. Known side effect (the one the
forum thread reports): while the proportional action alone exceeds the range, the integral is
pushed the other way and has to recover as the error shrinks.

Discretisation: positional form at the control sample T; the derivative is the backward difference
of the measurement (no filter: Table 7's Td is tiny), with y_{-1} = y_0 on the first sample.
"""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field

from upes_twin.control.controller import VOLTAGE_MAX_V, VOLTAGE_MIN_V

SECONDS_PER_MINUTE = 60.0

#: Table 7 (Kp, KI, KD) per joint kind, read in the LabVIEW convention as (Kc [V/N], Ti [min],
#: Td [min]).
TABLE7 = {
    "shoulder": (0.0123, 0.0019, 0.0001),
    "elbow": (0.0104, 0.002, 0.001),
}


def labview_to_parallel(kc: float, ti_min: float, td_min: float) -> tuple[float, float, float]:
    """(Kp [V/N], Ki [V/(N s)], Kd [V s/N]) of LabVIEW's Kc [V/N], Ti [min], Td [min]."""
    return kc, kc / (ti_min * SECONDS_PER_MINUTE), kc * td_min * SECONDS_PER_MINUTE


class Pid:
    """PID force control in NI LabVIEW's convention (Table 7), or the parallel form."""

    class Params(BaseModel):
        """PID gains (Table 7)."""

        model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

        kc: float = Field(
            gt=0, description="labview: controller gain Kc [V/N]; parallel: Kp [V/N]; Table 7 'Kp'"
        )
        ti: float = Field(
            gt=0,
            description="labview: integral time Ti [min]; parallel: Ki [V/(N s)]; Table 7 'KI'",
        )
        td: float = Field(
            ge=0,
            description="labview: derivative time Td [min]; parallel: Kd [V s/N]; Table 7 'KD'",
        )
        form: Literal["labview", "parallel"] = Field(
            "labview",
            description="how kc, ti, td are read [-]; NI PID.vi (Ti, Td in minutes) or parallel",
        )

    DEFAULTS: ClassVar = {
        kind: {"kc": kc, "ti": ti, "td": td} for kind, (kc, ti, td) in TABLE7.items()
    }
    SIGNALS: ClassVar = ("error", "p_term", "i_term", "d_term")

    @staticmethod
    def gains(params: Params) -> tuple[float, float, float]:
        """Parallel gains (Kp [V/N], Ki [V/(N s)], Kd [V s/N]) the controller actually uses."""
        if params.form == "labview":
            return labview_to_parallel(params.kc, params.ti, params.td)
        return params.kc, params.ti, params.td

    def configure(self, params: Params, dt: float) -> None:
        """Gains from ``params`` at the sample time ``dt`` [s]."""
        self.params = params
        self.dt = float(dt)
        kp, ki, kd = self.gains(params)
        self._kp = kp
        self._ki_half_t = 0.5 * ki * dt
        self._kd_over_t = kd / dt
        self.reset()

    def reset(self) -> None:
        """Zero integral; the next sample is treated as the first (no derivative kick)."""
        self._first = True
        self._y_prev = 0.0
        self._e_prev = 0.0
        self._ui = 0.0
        self._sig = (0.0, 0.0, 0.0, 0.0)

    def update(self, t: float, y: float, xd: float, vd: float, ad: float) -> float:
        """Regulator voltage [V] from the measured force y [N] and the desired force xd [N]."""
        e = xd - y
        if self._first:
            self._first = False
            self._y_prev = y
            self._e_prev = e
        up = self._kp * e
        ud = -self._kd_over_t * (y - self._y_prev)
        ui = self._ui + self._ki_half_t * (e + self._e_prev)
        u = up + ui + ud
        # clamp the integrator so that the output stays in range (the output is then exactly
        # at the limit); not (u >= min) also catches NaN, which gives 0 V
        if u > VOLTAGE_MAX_V:
            ui -= u - VOLTAGE_MAX_V
            u = VOLTAGE_MAX_V
        elif not u >= VOLTAGE_MIN_V:
            ui = VOLTAGE_MIN_V - up - ud
            u = VOLTAGE_MIN_V
        self._ui = ui
        self._y_prev = y
        self._e_prev = e
        self._sig = (e, up, ui, ud)
        return u

    def signals(self) -> tuple[float, ...]:
        """(error [N], P term [V], I term [V], D term [V]) of the latest sample."""
        return self._sig

    @staticmethod
    def describe(params: Params) -> str:
        """The parallel gains the controller uses."""
        kp, ki, kd = Pid.gains(params)
        return f"{params.form} form: Kp = {kp:.4g} V/N, Ki = {ki:.4g} V/(N s), Kd = {kd:.4g} V s/N"
