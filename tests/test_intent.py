"""Intent sources: the scripted default, the registry, and the sEMG gesture recogniser plugin.

Until pyproject.toml registers the group ``upes_twin.intent_sources``, the registry tests install
the two built-in sources by monkeypatching the entry-point lookup (fixture ``builtin_sources``).
"""

from __future__ import annotations

from importlib.metadata import EntryPoint

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from upes_twin_controllers.semg_intent import (
    ADC_MAX,
    ADC_MIN,
    FEATURES,
    FS_HZ,
    N_CHANNELS,
    Lda,
    SemgGestureIntent,
    SemgParams,
    SyntheticForearm,
    confusion_matrix,
    evaluate_recognizer,
    format_confusion,
    window_features,
)

import upes_twin.control.intent as intent
from upes_twin.control.intent import (
    GESTURE_MODES,
    GESTURES,
    GestureScript,
    IntentSource,
    ScriptedIntent,
)
from upes_twin.control.modes import PRESETS, ModeManager
from upes_twin.errors import ConfigError

DT_S = 0.005
#: Accuracy the recogniser must reach on the seeded test session (stated threshold).
MIN_ACCURACY = 0.90
EVENTS = [(2.0, "fist"), (6.0, "wave_in"), (10.0, "pinch"), (14.0, "wave_out"),
          (18.0, "fingers_spread")]  # fmt: skip


@pytest.fixture
def builtin_sources(monkeypatch):
    """Entry points for 'scripted' and 'semg' as pyproject.toml will declare them."""
    eps = [
        EntryPoint("scripted", "upes_twin.control.intent:ScriptedIntent", intent.ENTRY_POINT_GROUP),
        EntryPoint(
            "semg", "upes_twin_controllers.semg_intent:SemgGestureIntent", intent.ENTRY_POINT_GROUP
        ),
    ]
    monkeypatch.setattr(intent, "entry_points", lambda group: [e for e in eps if e.group == group])
    intent._entry_points.cache_clear()
    yield eps
    intent._entry_points.cache_clear()


def run_source(source, duration_s: float) -> list[tuple[float, str]]:
    """(t, mode) of every request over the run, sampled at the control rate."""
    out = []
    for k in range(int(round(duration_s / DT_S)) + 1):
        mode = source.update(k * DT_S)
        if mode is not None:
            out.append((k * DT_S, mode))
    return out


# -- scripted -------------------------------------------------------------------------------------
def test_gesture_map_covers_the_five_modes():
    assert set(GESTURES) == set(GESTURE_MODES)
    assert GESTURE_MODES["rest"] is None
    assert sorted(m for m in GESTURE_MODES.values() if m) == sorted(PRESETS)


def test_scripted_source_maps_gestures_to_modes_at_their_sample():
    src = ScriptedIntent(GestureScript(events=EVENTS + [(20.0, "rest")]))
    assert isinstance(src, IntentSource)
    reqs = run_source(src, 25.0)
    assert [m for _, m in reqs] == ["heavy", "light", "overhead", "medium", "off"]
    assert [t for t, _ in reqs] == pytest.approx([2.0, 6.0, 10.0, 14.0, 18.0])
    src.reset(np.random.default_rng(0))
    assert run_source(src, 25.0) == reqs


def test_scripted_events_within_one_sample_give_the_last_mode():
    src = ScriptedIntent(GestureScript(events=[(1.001, "fist"), (1.002, "wave_in")]))
    assert src.update(1.0) is None
    assert src.update(1.005) == "light"
    assert src.update(1.010) is None


def test_unknown_gesture_is_refused_with_one_line(builtin_sources):
    with pytest.raises(ConfigError, match="unknown gesture 'snap'"):
        intent.source_params("scripted", {"events": [(1.0, "snap")]})


# -- registry -------------------------------------------------------------------------------------
def test_registry_lists_and_creates_the_builtin_sources(builtin_sources):
    assert intent.available() == ["scripted", "semg"]
    assert intent.source_class("semg") is SemgGestureIntent
    src = intent.create("scripted", {"events": EVENTS}, np.random.default_rng(0))
    assert isinstance(src, ScriptedIntent)
    assert src.update(2.0) == "heavy"
    semg = intent.create("semg", {"events": EVENTS}, np.random.default_rng(0))
    assert isinstance(semg, IntentSource)
    with pytest.raises(ConfigError, match="unknown intent source 'myo2'; installed: scripted"):
        intent.source_class("myo2")


def test_registry_refuses_a_name_registered_twice(monkeypatch):
    eps = [
        EntryPoint("scripted", "upes_twin.control.intent:ScriptedIntent", intent.ENTRY_POINT_GROUP),
        EntryPoint("scripted", "other.module:Thing", intent.ENTRY_POINT_GROUP),
    ]
    monkeypatch.setattr(intent, "entry_points", lambda group: eps)
    intent._entry_points.cache_clear()
    try:
        with pytest.raises(ConfigError, match="registered twice"):
            intent.available()
    finally:
        intent._entry_points.cache_clear()


# -- features and LDA -----------------------------------------------------------------------------
def test_hudgins_features_of_a_known_window():
    """Alternating +-5 counts over 40 samples: MAV 5, WL 39 x 10, 39 zero crossings, 38 slope
    sign changes; a constant channel has none."""
    w = np.zeros((40, N_CHANNELS))
    w[:, 0] = 5 * (-1.0) ** np.arange(40)
    w[:, 1] = 7.0
    f = window_features(w, 40, 10, threshold=2.0).reshape(len(FEATURES), N_CHANNELS)
    assert f.shape == (4, 8)
    assert f[0, 0] == pytest.approx(np.log1p(5.0)) and f[1, 0] == pytest.approx(np.log1p(390.0))
    assert (f[2, 0], f[3, 0]) == (39, 38)
    assert f[0, 1] == pytest.approx(np.log1p(7.0)) and (f[1, 1], f[2, 1], f[3, 1]) == (0, 0, 0)
    # Below the threshold nothing is counted.
    f = window_features(0.5 * w, 40, 10, threshold=6.0).reshape(4, N_CHANNELS)
    assert (f[2, 0], f[3, 0]) == (0, 0)


def test_lda_reaches_the_bayes_accuracy_of_two_gaussians():
    """Unit-variance classes 2 apart: Bayes accuracy Phi(1) = 0.8413."""
    rng = np.random.default_rng(5)
    y = rng.integers(0, 2, 40000)
    x = rng.standard_normal((40000, 3))
    x[:, 0] += 2.0 * y - 1.0
    lda = Lda().fit(x[:20000], y[:20000], 2)
    acc = np.mean(lda.predict(x[20000:]) == y[20000:])
    assert acc == pytest.approx(0.8413, abs=0.01)


def test_synthetic_forearm_gives_myo_like_samples():
    fa = SyntheticForearm(SemgParams().forearm, np.random.default_rng(0))
    labels = np.repeat(np.arange(len(GESTURES)), int(FS_HZ))
    emg = fa.generate(labels)
    assert emg.dtype == np.int8 and emg.shape == (len(labels), N_CHANNELS)
    assert emg.min() >= ADC_MIN and emg.max() <= ADC_MAX
    rms = [np.sqrt(np.mean(emg[labels == g].astype(float) ** 2)) for g in range(len(GESTURES))]
    assert rms[GESTURES.index("rest")] < 0.3 * rms[GESTURES.index("fist")]


# -- the recogniser's confusion matrix ------------------------------------------------------------
def test_confusion_matrix_of_the_seeded_test_session():
    ev = evaluate_recognizer(np.random.default_rng(0))
    cm = ev.confusion
    k = len(GESTURES)
    assert cm.shape == (k, k)
    assert_array_equal(cm.sum(axis=1), ev.test_counts)
    # Six test repetitions of 3 s holds: 53 windows of 200 ms each after the 200 ms settle.
    assert_array_equal(ev.test_counts[1:], 6 * 53)
    assert MIN_ACCURACY <= ev.accuracy < 1.0
    assert ev.accuracy == pytest.approx(np.trace(cm) / cm.sum())
    table = format_confusion(cm)
    assert all(g in table for g in GESTURES) and f"accuracy {ev.accuracy:.4f}" in table


def test_confusion_counts_and_same_seed_same_matrix():
    assert_array_equal(confusion_matrix(np.array([0, 1, 1, 2]), np.array([0, 1, 2, 2]), 3),
                       [[1, 0, 0], [0, 1, 1], [0, 0, 1]])  # fmt: skip
    a = evaluate_recognizer(np.random.default_rng(3))
    b = evaluate_recognizer(np.random.default_rng(3))
    assert_array_equal(a.confusion, b.confusion)
    c = evaluate_recognizer(np.random.default_rng(4))
    assert not np.array_equal(a.confusion, c.confusion)


@pytest.mark.parametrize("seed", [1, 2, 5])
def test_accuracy_holds_for_other_wearers(seed):
    assert evaluate_recognizer(np.random.default_rng(seed)).accuracy >= MIN_ACCURACY


# -- the sEMG source online -----------------------------------------------------------------------
def test_semg_source_requests_the_scripted_modes_with_latency():
    src = SemgGestureIntent(SemgParams(events=EVENTS))
    src.reset(np.random.default_rng(1))
    reqs = run_source(src, 22.0)
    assert [m for _, m in reqs] == ["heavy", "light", "overhead", "medium", "off"]
    for (t, _), (t_ev, _) in zip(reqs, EVENTS, strict=True):
        assert 0.1 <= t - t_ev <= 0.5
    # Same seed, same run.
    src.reset(np.random.default_rng(1))
    assert run_source(src, 22.0) == reqs


class _Fixed:
    """A stand-in classifier that returns a scripted sequence of gesture indices."""

    def __init__(self, labels):
        self.labels = list(labels)

    def predict(self, x):
        return np.array([self.labels.pop(0) if self.labels else 0])


def test_misrecognition_changes_the_mode_and_the_vote_debounces():
    """The wearer rests throughout; the recogniser's mistakes reach the mode manager: one wrong
    window changes nothing, three of five request the wrong gesture's mode."""
    src = SemgGestureIntent(SemgParams(events=[]))
    src.reset(np.random.default_rng(0))
    fist, rest = GESTURES.index("fist"), 0
    src.lda = _Fixed([rest] * 4 + [fist] + [rest] * 5 + [fist, rest, fist, fist])
    reqs = run_source(src, 1.0)
    assert [m for _, m in reqs] == ["heavy"]
    manager = ModeManager()
    manager.request(reqs[0][0], reqs[0][1])
    assert manager.mode == "heavy"
    assert all(true == "rest" for _, true, _, _ in src.log)


def test_semg_params_refuse_gestures_without_a_pattern(builtin_sources):
    with pytest.raises(ConfigError, match="no sEMG pattern"):
        intent.source_params("semg", {"gesture_modes": {"rest": None, "snap": "off"}})
