"""A third-party controller plugin used by the test suite: a relay with hysteresis (bang-bang)."""

from __future__ import annotations

from typing import ClassVar

from pydantic import BaseModel, ConfigDict, Field


class Hysteretic:
    """Relay with hysteresis: u_on below xd - band, 0 V above xd + band, else hold."""

    class Params(BaseModel):
        """Relay settings."""

        model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

        u_on: float = Field(gt=0, le=10, description="voltage when on [V]; chosen")
        band: float = Field(gt=0, description="half width of the hysteresis band [N]; chosen")

    DEFAULTS: ClassVar = {
        "shoulder": {"u_on": 4.0, "band": 5.0},
        "elbow": {"u_on": 4.0, "band": 5.0},
    }
    SIGNALS: ClassVar = ("on",)

    def configure(self, params: Params, dt: float) -> None:
        """Keep the settings; the relay has no dynamics of its own."""
        self._u_on = params.u_on
        self._band = params.band
        self.reset()

    def reset(self) -> None:
        """Start off."""
        self._on = False

    def update(self, t: float, y: float, xd: float, vd: float, ad: float) -> float:
        """u_on [V] or 0 V from the measured force y [N] and the desired force xd [N]."""
        if y < xd - self._band:
            self._on = True
        elif y > xd + self._band:
            self._on = False
        return self._u_on if self._on else 0.0

    def signals(self) -> tuple[float, ...]:
        """(1.0 when on, else 0.0)."""
        return (1.0 if self._on else 0.0,)


class Failing(Hysteretic):
    """The relay, whose update raises from ``fail_at_s`` on (a plugin with a bug)."""

    class Params(Hysteretic.Params):
        """Relay settings and when to fail."""

        fail_at_s: float = Field(ge=0, description="first sample time that raises [s]; chosen")

    DEFAULTS: ClassVar = {
        kind: {**gains, "fail_at_s": 0.5} for kind, gains in Hysteretic.DEFAULTS.items()
    }

    def configure(self, params: Params, dt: float) -> None:
        """Keep the settings and the failure time."""
        self._fail_at = params.fail_at_s
        super().configure(params, dt)

    def update(self, t: float, y: float, xd: float, vd: float, ad: float) -> float:
        """The relay's voltage [V] until ``fail_at_s``, then ValueError."""
        if t >= self._fail_at:
            raise ValueError(f"measured force {y:.1f} N out of range")
        return super().update(t, y, xd, vd, ad)
