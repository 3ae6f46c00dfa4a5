"""Performance measures of a run, per joint: those of Tables 4 and 6 and of the jump tests.

Definitions (forces in N, times in s, all computed on the 200 Hz samples the controller saw):

- ``max_abs_error_N``, ``rmse_N``: of the measured force against the desired one over the whole
  run, as in the paper's Tables 4 and 6.
- After a jump of the reference at ``t_jump`` from level a to level b (jump d = b - a), with the
  error taken in the jump's direction, e = (y - b) sign(d) (positive: past the new target):
  ``overshoot_N`` = max(e, 0) after the jump; ``undershoot_N`` = the largest rebound back to the
  approach side after the first pass of the target, max(-e, 0) after it (0 if never passed);
  ``zero_crossings``: sign changes of the error with a dead band of ``BAND_FRACTION`` |d|, so
  noise around zero does not count; ``settling_s``: time from the jump until |y - b| stays within
  the same band; ``saturated_s``: time the voltage spends at 0 V or 10 V after the jump.
"""

from __future__ import annotations

import numpy as np

#: Dead band for zero crossings and settling, as a fraction of the jump (the usual 2 % band).
BAND_FRACTION = 0.02


def tracking(y: np.ndarray, xd: np.ndarray) -> dict[str, float]:
    """Maximum absolute error and RMSE [N] of measured ``y`` against desired ``xd``."""
    err = y - xd
    return {
        "max_abs_error_N": float(np.max(np.abs(err))),
        "rmse_N": float(np.sqrt(np.mean(err**2))),
    }


def count_crossings(err: np.ndarray, band: float) -> int:
    """Sign changes of ``err`` where each change must go from below -band to above +band."""
    state = 0
    crossings = 0
    for value in err[np.abs(err) > band]:
        side = 1 if value > 0 else -1
        if state and side != state:
            crossings += 1
        state = side
    return crossings


def jump_response(
    t: np.ndarray,
    y: np.ndarray,
    xd: np.ndarray,
    u: np.ndarray,
    t_jump: float,
    u_min: float = 0.0,
    u_max: float = 10.0,
) -> dict[str, float]:
    """Overshoot, undershoot [N], zero crossings, settling and saturated time [s] after a jump."""
    k = int(np.searchsorted(t, t_jump))
    before, after = xd[max(k - 1, 0)], xd[k]
    d = after - before
    direction = 1.0 if d >= 0 else -1.0
    band = BAND_FRACTION * abs(d)
    e = (y[k:] - xd[k:]) * direction
    past = np.nonzero(e > 0)[0]
    undershoot = float(np.max(np.maximum(-e[past[0] :], 0.0))) if past.size else 0.0
    outside = np.nonzero(np.abs(e) > band)[0]
    settled_at = (
        t[k + outside[-1] + 1]
        if outside.size and k + outside[-1] + 1 < t.size
        else (t[-1] if outside.size else t[k])
    )
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    saturated = np.count_nonzero((u[k:] <= u_min + 1e-9) | (u[k:] >= u_max - 1e-9)) * dt
    return {
        "overshoot_N": float(max(np.max(e), 0.0)),
        "undershoot_N": undershoot,
        "zero_crossings": count_crossings(e, band),
        "settling_s": float(settled_at - t_jump),
        "saturated_s": float(saturated),
    }
