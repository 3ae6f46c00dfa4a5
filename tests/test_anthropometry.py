"""Winter's segment fractions, the subject presets of Table 8 and the wearer's validation."""

import pytest
from numpy.testing import assert_allclose
from pydantic import ValidationError

from upes_twin.wearer import anthropometry as a
from upes_twin.wearer.anthropometry import SUBJECTS, Wearer, segments, shoulder_width_m


def test_winter_table_4_1_fractions():
    # Winter 2009, Table 4.1 (mass/M, COM/L from proximal, r_g(COM)/L) and Fig. 4.1 (L/H).
    assert a.UPPER_ARM == (0.028, 0.186, 0.436, 0.322)
    assert a.FOREARM == (0.016, 0.146, 0.430, 0.303)
    assert a.HAND == (0.006, 0.108, 0.506, 0.297)
    assert a.FOREARM_HAND == (0.022, 0.146, 0.682, 0.468)
    assert a.SHOULDER_WIDTH_FRACTION == 0.259
    assert a.SHOULDER_HEIGHT_FRACTION == 0.818


def test_forearm_hand_row_is_forearm_plus_hand_mass():
    # Winter's combined row must carry the mass of its two parts (0.016 + 0.006 = 0.022 M).
    assert_allclose(a.FOREARM_HAND.mass, a.FOREARM.mass + a.HAND.mass, rtol=1e-12)
    # Its tabulated COM (0.682 L_forearm) agrees with the composition of the two rows within 1 %.
    w = Wearer()
    s = segments(w)
    composed = (
        s["forearm"].mass_kg * s["forearm"].com_m
        + s["hand"].mass_kg * (s["forearm"].length_m + s["hand"].com_m)
    ) / (s["forearm"].mass_kg + s["hand"].mass_kg)
    assert_allclose(s["forearm_hand"].com_m, composed, rtol=0.01)


def test_subjects_of_table_8():
    expected = {
        "subject1": (1.78, 72.0),
        "subject2": (1.73, 69.0),
        "subject3": (1.79, 86.0),
        "subject4": (1.69, 58.0),
    }
    for name, (h, m) in expected.items():
        assert (SUBJECTS[name].height_m, SUBJECTS[name].mass_kg) == (h, m)
    assert SUBJECTS["default"] == Wearer(height_m=1.75, mass_kg=70.0)


def test_default_wearer_segments():
    s = segments(Wearer())  # 1.75 m, 70 kg
    assert_allclose(s["upper_arm"].mass_kg, 1.96, rtol=1e-12)  # 0.028 x 70 kg
    assert_allclose(s["upper_arm"].length_m, 0.3255, rtol=1e-12)  # 0.186 x 1.75 m
    assert_allclose(s["upper_arm"].com_m, 0.436 * 0.3255, rtol=1e-12)
    assert_allclose(s["upper_arm"].gyration_m, 0.322 * 0.3255, rtol=1e-12)
    assert_allclose(s["forearm_hand"].mass_kg, 1.54, rtol=1e-12)  # 0.022 x 70 kg
    assert_allclose(s["forearm_hand"].com_m, 0.682 * 0.2555, rtol=1e-12)
    assert_allclose(s["forearm_hand"].inertia_kg_m2, 1.54 * (0.468 * 0.2555) ** 2, rtol=1e-12)
    assert_allclose(s["hand"].length_m, 0.189, rtol=1e-12)
    assert_allclose(shoulder_width_m(Wearer()), 0.45325, rtol=1e-12)


@pytest.mark.parametrize("name", sorted(SUBJECTS))
def test_arm_mass_is_five_percent_of_body_mass(name):
    w = SUBJECTS[name]
    s = segments(w)
    assert_allclose(s["upper_arm"].mass_kg + s["forearm_hand"].mass_kg, 0.05 * w.mass_kg, rtol=0.01)


def test_lengths_scale_with_height():
    short, tall = segments(Wearer(height_m=1.5)), segments(Wearer(height_m=2.0))
    for key in ("upper_arm", "forearm", "hand", "forearm_hand"):
        assert_allclose(tall[key].length_m / short[key].length_m, 2.0 / 1.5, rtol=1e-12)
        assert_allclose(tall[key].mass_kg, short[key].mass_kg, rtol=1e-12)  # same 70 kg


@pytest.mark.parametrize(
    "kwargs",
    [
        {"mass_kg": -1.0},
        {"mass_kg": 0.0},
        {"height_m": -1.75},
        {"height_m": 3.0},
        {"mass_kg": float("nan")},
        {"weight": 70.0},
    ],
)
def test_bad_wearer_is_rejected(kwargs):
    with pytest.raises(ValidationError):
        Wearer(**kwargs)


def test_wearer_is_frozen():
    with pytest.raises(ValidationError):
        Wearer().height_m = 1.9  # type: ignore[misc]
