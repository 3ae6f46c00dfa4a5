"""sEMG gesture recogniser as an intent source: a synthetic Myo-like forearm, time-domain features
and a linear discriminant, so recognition errors reach the mode manager as on the device.

8 channels at 200 Hz, 8-bit samples like the Myo armband (paper Table 2); features after Hudgins,
Parker & Scott, IEEE TBME 40(1):82-94, 1993 (MAV, WL, ZC, SSC over 200 ms windows stepped by
50 ms); an LDA trained per wearer at ``reset``; a majority vote over the last windows requests a
mode. The signal model, the recogniser and the debouncing: docs/controllers.md, "The sEMG intent
source".
"""

from __future__ import annotations

import bisect
import math
from collections import Counter, deque
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from upes_twin.control.intent import GESTURES, GestureScript
from upes_twin.errors import ConfigError

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
FArray = NDArray[np.float64]

#: Myo armband raw EMG: sample rate [Hz], channels, signed 8-bit range [counts] (paper Table 2).
FS_HZ = 200.0
N_CHANNELS = 8
ADC_MIN, ADC_MAX = -128, 127
#: Electrode angles around the forearm [rad].
ELECTRODE_RAD = 2.0 * np.pi * np.arange(N_CHANNELS) / N_CHANNELS
#: Feature names per channel, in the order of the feature vector's blocks.
FEATURES = ("log_mav", "log_wl", "zc", "ssc")

#: Activation bumps per gesture: (amplitude [-], centre angle [rad], von Mises concentration [-]).
#: Assumption, after the forearm anatomy: flexor carpi and digitorum on the palm side (~pi/2),
#: extensors on the back (~3 pi/2); a fist co-contracts both.
PATTERNS: dict[str, tuple[tuple[float, float, float], ...]] = {
    "rest": (),
    "fist": ((0.60, 0.5 * np.pi, 0.8), (0.50, 1.5 * np.pi, 0.8)),
    "wave_in": ((0.70, 0.5 * np.pi - 0.2, 2.0),),
    "wave_out": ((0.70, 1.5 * np.pi + 0.25, 2.0),),
    "fingers_spread": ((0.55, 1.5 * np.pi - 0.3, 2.0),),
    "pinch": ((0.20, 0.5 * np.pi + 0.25, 2.5),),
}


class ForearmParams(BaseModel):
    """Synthetic sEMG of one wearer's forearm under an 8-electrode armband."""

    model_config = _STRICT
    full_activation_counts: float = Field(
        45.0,
        gt=0,
        le=127,
        description="sEMG rms at activation 1 [counts of the 8-bit ADC]; "
        "source: assumption (strong contractions fill most of the Myo's +-128 range)",
    )
    baseline_activation: float = Field(
        0.03, ge=0, le=1, description="tonic activation at rest [-]; source: assumption"
    )
    noise_counts: float = Field(
        1.2,
        ge=0,
        le=50,
        description="amplifier and electrode noise rms [counts]; source: "
        "assumption (about one LSB, plus the rounding to 8 bit)",
    )
    activation_tau_s: float = Field(
        0.04,
        gt=0,
        le=1,
        description="time constant of muscle activation, one lumped lag [s]; source: "
        "literature: activation 10-20 ms, deactivation 25-200 ms (Zajac, Crit. Rev. Biomed. "
        "Eng. 17(4), 1989)",
    )
    band_hz: tuple[float, float] = Field(
        (20.0, 95.0),
        description="passband of the sEMG at 200 Hz sampling [Hz]; source: "
        "assumption (sEMG 20-450 Hz, cut by the Myo's 100 Hz Nyquist limit)",
    )
    electrode_gain_sd: float = Field(
        0.2,
        ge=0,
        le=2,
        description="spread of per-electrode gain, lognormal sd [-]; source: "
        "assumption (skin contact and placement)",
    )
    pattern_sd: float = Field(
        0.15,
        ge=0,
        le=2,
        description="per-wearer spread of bump amplitudes (lognormal sd) and "
        "centres (sd [rad]) [-]; source: assumption (anatomy)",
    )
    effort_sd: float = Field(
        0.3,
        ge=0,
        le=2,
        description="per-repetition spread of effort, lognormal sd [-]; "
        "source: assumption (a wearer never repeats a gesture with the same force)",
    )
    rotation_sd_rad: float = Field(
        0.12,
        ge=0,
        le=1,
        description="per-repetition rotation of the pattern (armband slip, "
        "forearm pronation) [rad]; source: assumption",
    )
    modulation_sd: float = Field(
        0.25,
        ge=0,
        le=2,
        description="within-hold fluctuation of each channel's activation, "
        "lognormal sd of an Ornstein-Uhlenbeck factor [-]; source: assumption (motor-unit "
        "recruitment and force tremor while holding a gesture)",
    )
    modulation_tau_s: float = Field(
        0.3, gt=0, le=10, description="correlation time of that fluctuation [s]; source: assumption"
    )


class SemgParams(GestureScript):
    """The wearer's gestures (as for the scripted source), the forearm and the recogniser."""

    gesture_hold_s: float = Field(
        1.0,
        gt=0,
        le=60,
        description="how long the wearer holds each scripted gesture before "
        "relaxing to rest [s]; source: assumption",
    )
    window_s: float = Field(
        0.2,
        gt=0,
        le=2,
        description="feature window [s] (40 samples); source: Hudgins et al. "
        "1993 and common practice (150-250 ms)",
    )
    step_s: float = Field(
        0.05,
        gt=0,
        le=2,
        description="window step, one decision per step [s]; source: assumption (common practice)",
    )
    vote_windows: int = Field(
        5, ge=1, le=50, description="decisions in the majority vote [-]; source: assumption"
    )
    threshold_counts: float = Field(
        2.0,
        ge=0,
        le=50,
        description="noise threshold of zero crossings and slope sign "
        "changes [counts]; source: Hudgins et al. 1993 (a threshold above the noise)",
    )
    train_repetitions: int = Field(
        4,
        ge=1,
        le=50,
        description="repetitions of each gesture in the calibration session "
        "[-]; source: assumption",
    )
    train_hold_s: float = Field(
        3.0, gt=0, le=60, description="hold per calibration repetition [s]; source: assumption"
    )
    forearm: ForearmParams = ForearmParams()

    @model_validator(mode="after")
    def _recognisable(self) -> SemgParams:
        unknown = [g for g in self.gesture_modes if g not in GESTURES]
        if unknown:
            raise ValueError(
                f"gestures {unknown} have no sEMG pattern; allowed: {', '.join(GESTURES)}"
            )
        if self.window_s < self.step_s:
            raise ValueError("window_s must be at least step_s")
        return self


# -- signal ---------------------------------------------------------------------------------------
class SyntheticForearm:
    """Stateful 8-channel sEMG generator for one wearer; all draws from the generator given."""

    def __init__(self, params: ForearmParams, rng: np.random.Generator) -> None:
        import scipy.signal  # here, not at import: loading scipy.signal costs 0.7 s

        self.params = params
        self.rng = rng
        p = params
        self.electrode_gain = np.exp(rng.normal(0.0, p.electrode_gain_sd, N_CHANNELS))
        # Per wearer: each bump's amplitude and centre.
        self._bumps = {
            g: tuple(
                (a * math.exp(rng.normal(0.0, p.pattern_sd)), c + rng.normal(0.0, p.pattern_sd), k)
                for a, c, k in bumps
            )
            for g, bumps in PATTERNS.items()
        }
        lo, hi = (f / (FS_HZ / 2.0) for f in p.band_hz)
        self._sos = scipy.signal.butter(2, [lo, min(hi, 0.99)], btype="band", output="sos")
        impulse = scipy.signal.sosfilt(self._sos, np.r_[1.0, np.zeros(4095)])
        self._unit = 1.0 / math.sqrt(float(np.sum(impulse**2)))
        self._alpha = 1.0 - math.exp(-1.0 / (FS_HZ * p.activation_tau_s))
        self.reset()

    def reset(self) -> None:
        """Relaxed muscles, filters at rest (the wearer's patterns are kept)."""
        self._zi = np.zeros((self._sos.shape[0], 2, N_CHANNELS))
        self._act = np.full(N_CHANNELS, self.params.baseline_activation)
        self._gesture = -1
        self._target = self._act.copy()
        self._mod = np.zeros(N_CHANNELS)

    def pattern(self, gesture: str, effort: float = 1.0, rotation_rad: float = 0.0) -> FArray:
        """Activation per electrode [-] (8,) of a gesture at an effort and armband rotation."""
        act = np.full(N_CHANNELS, self.params.baseline_activation)
        for a, c, k in self._bumps[gesture]:
            act += effort * a * np.exp(k * (np.cos(ELECTRODE_RAD - c - rotation_rad) - 1.0))
        return act

    def generate(self, gestures: NDArray[np.int_]) -> NDArray[np.int8]:
        """sEMG [counts] (n, 8) for n samples whose gesture indices (into GESTURES) are given;
        a change of gesture starts a new repetition (new effort and rotation)."""
        import scipy.signal

        p, n = self.params, len(gestures)
        act = np.empty((n, N_CHANNELS))
        a, alpha = self._act, self._alpha
        # Ornstein-Uhlenbeck log-modulation, exact discretisation, stationary sd modulation_sd.
        rho = math.exp(-1.0 / (FS_HZ * p.modulation_tau_s))
        kick = p.modulation_sd * math.sqrt(1.0 - rho**2) * self.rng.standard_normal((n, N_CHANNELS))
        mod = self._mod
        for k in range(n):
            g = int(gestures[k])
            if g != self._gesture:
                self._gesture = g
                effort = math.exp(self.rng.normal(0.0, p.effort_sd))
                rotation = self.rng.normal(0.0, p.rotation_sd_rad)
                self._target = self.pattern(GESTURES[g], effort, rotation)
            a = a + alpha * (self._target - a)
            mod = rho * mod + kick[k]
            act[k] = a * np.exp(mod)
        self._act, self._mod = a, mod
        white = self.rng.standard_normal((n, N_CHANNELS))
        band, self._zi = scipy.signal.sosfilt(self._sos, white, axis=0, zi=self._zi)
        x = p.full_activation_counts * self.electrode_gain * act * band * self._unit
        x += p.noise_counts * self.rng.standard_normal((n, N_CHANNELS))
        return np.clip(np.rint(x), ADC_MIN, ADC_MAX).astype(np.int8)


# -- features and classifier ----------------------------------------------------------------------
def window_features(emg: NDArray, window: int, step: int, threshold: float) -> FArray:
    """Hudgins features of every window (length ``window``, every ``step`` samples) of emg (n, 8):
    (m, 32) as blocks log(1 + MAV), log(1 + WL), ZC, SSC, one column per channel in each block.

    A zero crossing counts if the sign changes and |x_k - x_k+1| >= threshold [counts]; a slope
    sign change at x_k if the slope changes sign and |x_k - x_k-1| or |x_k - x_k+1| >= threshold
    (Hudgins et al. 1993).
    """
    x = np.asarray(emg, dtype=float)
    if len(x) < window:
        return np.zeros((0, len(FEATURES) * x.shape[1]))
    w = np.lib.stride_tricks.sliding_window_view(x, window, axis=0)[::step]  # (m, 8, window)
    d = np.diff(w, axis=2)
    mav = np.mean(np.abs(w), axis=2)
    wl = np.sum(np.abs(d), axis=2)
    zc = np.sum((w[..., :-1] * w[..., 1:] < 0) & (np.abs(d) >= threshold), axis=2)
    big = np.maximum(np.abs(d[..., :-1]), np.abs(d[..., 1:])) >= threshold
    ssc = np.sum((d[..., :-1] * d[..., 1:] < 0) & big, axis=2)
    return np.concatenate([np.log1p(mav), np.log1p(wl), zc, ssc], axis=1)


class Lda:
    """Linear discriminant analysis: Gaussian classes with one pooled covariance (numpy only).

    Features are standardised; the covariance is shrunk toward its mean variance by
    ``shrinkage`` so that constant or collinear features do not make it singular.
    """

    def __init__(self, shrinkage: float = 1e-2) -> None:
        self.shrinkage = shrinkage

    def fit(self, x: FArray, y: NDArray[np.int_], n_classes: int) -> Lda:
        """Train on features x (n, d) with labels y (n,) in 0..n_classes-1; every class needed."""
        counts = np.bincount(y, minlength=n_classes)
        if np.any(counts == 0):
            raise ConfigError(
                f"LDA: class(es) {np.flatnonzero(counts == 0).tolist()} have no training windows"
            )
        self.mean_, self.scale_ = x.mean(axis=0), x.std(axis=0) + 1e-12
        z = (x - self.mean_) / self.scale_
        mu = np.stack([z[y == k].mean(axis=0) for k in range(n_classes)])
        centred = z - mu[y]
        cov = centred.T @ centred / max(len(z) - n_classes, 1)
        d = cov.shape[0]
        cov = (1 - self.shrinkage) * cov + self.shrinkage * np.trace(cov) / d * np.eye(d)
        self.coef_ = np.linalg.solve(cov, mu.T)  # (d, K)
        self.intercept_ = -0.5 * np.sum(mu.T * self.coef_, axis=0) + np.log(counts / len(y))
        return self

    def decision_function(self, x: FArray) -> FArray:
        """Discriminant scores (n, K): larger is more likely."""
        return ((x - self.mean_) / self.scale_) @ self.coef_ + self.intercept_

    def predict(self, x: FArray) -> NDArray[np.int_]:
        """Most likely class of each row of x (n, d)."""
        return np.argmax(self.decision_function(x), axis=1)


def confusion_matrix(
    y_true: NDArray[np.int_], y_pred: NDArray[np.int_], n_classes: int
) -> NDArray[np.int_]:
    """Counts (K, K): row = true class, column = predicted class."""
    cm = np.zeros((n_classes, n_classes), dtype=int)
    np.add.at(cm, (np.asarray(y_true), np.asarray(y_pred)), 1)
    return cm


def format_confusion(cm: NDArray[np.int_], labels: tuple[str, ...] = GESTURES) -> str:
    """A printable confusion table (rows true, columns predicted) with recall and accuracy."""
    width = max(7, *(len(s) for s in labels)) + 1
    corner = "true \\ predicted"
    width = max(width, len(corner) - 1)
    head = f"{corner:<{width + 2}}" + "".join(f"{s:>{width}}" for s in labels)
    lines = [head + f"{'recall':>{width}}"]
    for i, row in enumerate(cm):
        recall = row[i] / row.sum() if row.sum() else float("nan")
        lines.append(
            f"{labels[i]:<{width + 2}}"
            + "".join(f"{v:>{width}d}" for v in row)
            + f"{recall:>{width}.3f}"
        )
    lines.append(f"accuracy {np.trace(cm) / cm.sum():.4f} over {cm.sum()} windows")
    return "\n".join(lines)


# -- sessions and evaluation ----------------------------------------------------------------------
def session_labels(
    rng: np.random.Generator, repetitions: int, hold_s: float, rest_s: float, lead_s: float = 1.0
) -> NDArray[np.int_]:
    """Per-sample gesture indices of a calibration session: each repetition holds every gesture
    except rest once (in a random order) for hold_s [s], with rest_s [s] of rest after each."""
    hold, rest = round(hold_s * FS_HZ), round(rest_s * FS_HZ)
    labels = [np.zeros(round(lead_s * FS_HZ), dtype=int)]
    for _ in range(repetitions):
        for g in rng.permutation(np.arange(1, len(GESTURES))):
            labels += [np.full(hold, g), np.zeros(rest, dtype=int)]
    return np.concatenate(labels)


def labelled_windows(
    emg: NDArray, labels: NDArray[np.int_], window: int, step: int, threshold: float, settle: int
) -> tuple[FArray, NDArray[np.int_]]:
    """Features and labels of the windows lying inside one gesture, ``settle`` samples or more
    after it started (the usual offline protocol: transitions are left out)."""
    x = window_features(emg, window, step, threshold)
    starts = np.arange(len(x)) * step
    change = np.r_[0, np.flatnonzero(np.diff(labels)) + 1]
    seg_start = change[np.searchsorted(change, starts + window - 1, side="right") - 1]
    keep = starts >= seg_start + settle
    return x[keep], labels[starts[keep] + window - 1]


@dataclass
class Evaluation:
    """A recogniser trained on one session and tested on another."""

    lda: Lda
    confusion: NDArray[np.int_]  #: (6, 6), rows true, columns predicted, GESTURES order
    test_counts: NDArray[np.int_]  #: (6,) test windows per true gesture
    accuracy: float
    train_accuracy: float

    def table(self) -> str:
        """The confusion table (see :func:`format_confusion`)."""
        return format_confusion(self.confusion)


def _train(
    params: SemgParams, forearm: SyntheticForearm, rng: np.random.Generator
) -> tuple[Lda, float]:
    window, step = round(params.window_s * FS_HZ), round(params.step_s * FS_HZ)
    labels = session_labels(rng, params.train_repetitions, params.train_hold_s, 2.0)
    emg = forearm.generate(labels)
    x, y = labelled_windows(emg, labels, window, step, params.threshold_counts, window)
    lda = Lda().fit(x, y, len(GESTURES))
    return lda, float(np.mean(lda.predict(x) == y))


def evaluate_recognizer(
    rng: np.random.Generator, params: SemgParams | None = None, test_repetitions: int = 6
) -> Evaluation:
    """Train on a calibration session and test on a second one of the same wearer."""
    params = params or SemgParams()
    forearm = SyntheticForearm(params.forearm, rng)
    lda, train_acc = _train(params, forearm, rng)
    window, step = round(params.window_s * FS_HZ), round(params.step_s * FS_HZ)
    forearm.reset()
    labels = session_labels(rng, test_repetitions, params.train_hold_s, 2.0)
    x, y = labelled_windows(
        forearm.generate(labels), labels, window, step, params.threshold_counts, window
    )
    cm = confusion_matrix(y, lda.predict(x), len(GESTURES))
    counts = np.bincount(y, minlength=len(GESTURES))
    return Evaluation(lda, cm, counts, float(np.trace(cm) / cm.sum()), train_acc)


# -- the intent source ----------------------------------------------------------------------------
class SemgGestureIntent:
    """Scripted gestures seen through a synthetic sEMG armband and an LDA recogniser.

    ``reset(rng)`` draws the wearer's forearm and trains the recogniser on a calibration session;
    ``update(t)`` generates the armband's samples up to t [s] (200 Hz, whole steps of
    ``step_s``), classifies each new window, votes and returns the requested mode or None.
    ``log`` keeps every decision as (t [s], true gesture, classified, voted).
    """

    Params: ClassVar[type[BaseModel]] = SemgParams

    def __init__(self, params: SemgParams | None = None) -> None:
        self.configure(params or SemgParams())

    def configure(self, params: BaseModel) -> None:
        """Take validated ``Params`` (a :class:`SemgParams`)."""
        if not isinstance(params, SemgParams):
            raise ConfigError(f"semg intent: expected SemgParams, got {type(params).__name__}")
        self.params = params
        self._window = round(params.window_s * FS_HZ)
        self._step = round(params.step_s * FS_HZ)
        events = params.sorted_events()
        self._ev_t = [round(t * FS_HZ) for t, _ in events]
        self._ev_g = [GESTURES.index(g) for _, g in events]
        self._hold = round(params.gesture_hold_s * FS_HZ)
        self.lda: Lda | None = None

    def reset(self, rng: np.random.Generator) -> None:
        """Draw the wearer (from a child of ``rng``), train on a calibration session, rewind."""
        child = rng.spawn(1)[0]
        self.forearm = SyntheticForearm(self.params.forearm, child)
        self.lda, self.train_accuracy = _train(self.params, self.forearm, child)
        self.forearm.reset()
        self._buf = np.zeros((0, N_CHANNELS), dtype=np.int8)
        self._n = 0
        self._votes: deque[int] = deque(maxlen=self.params.vote_windows)
        self._voted = 0
        self.log: list[tuple[float, str, str, str]] = []

    def true_gestures(self, k0: int, k1: int) -> NDArray[np.int_]:
        """Gesture index the wearer makes at samples k0..k1-1 (held, then rest)."""
        out = np.zeros(k1 - k0, dtype=int)
        for k in range(k0, k1):
            i = bisect.bisect_right(self._ev_t, k) - 1
            if i >= 0 and k < self._ev_t[i] + self._hold:
                out[k - k0] = self._ev_g[i]
        return out

    def update(self, t: float) -> str | None:
        """Mode requested at sample time t [s], or None."""
        if self.lda is None:
            raise ConfigError("semg intent: call reset(rng) before update")
        mode = None
        have = math.floor(t * FS_HZ + 1e-6) + 1  # samples at times <= t
        while self._n + self._step <= have:
            k0, k1 = self._n, self._n + self._step
            emg = self.forearm.generate(self.true_gestures(k0, k1))
            self._buf = np.concatenate([self._buf, emg])[-self._window :]
            self._n = k1
            if len(self._buf) < self._window:
                continue
            x = window_features(self._buf, self._window, self._step, self.params.threshold_counts)
            raw = int(self.lda.predict(x)[0])
            self._votes.append(raw)
            label, count = Counter(self._votes).most_common(1)[0]
            changed = count * 2 > len(self._votes) and label != self._voted
            if changed:
                self._voted = label
                mapped = self.params.gesture_modes.get(GESTURES[label])
                if mapped is not None:
                    mode = mapped
            self.log.append(
                (
                    (k1 - 1) / FS_HZ,
                    GESTURES[int(self.true_gestures(k1 - 1, k1)[0])],
                    GESTURES[raw],
                    GESTURES[self._voted],
                )
            )
        return mode
