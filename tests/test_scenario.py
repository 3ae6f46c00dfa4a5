"""Scenario files: the bundled ones validate, bad ones are refused naming the field."""

import pytest

from upes_twin.errors import ConfigError
from upes_twin.sim.scenario import (
    bundled,
    expand_sweep,
    load_scenario,
    parse_scenario,
    scenario_params,
)

BASE = {
    "name": "t",
    "duration_s": 1.0,
    "joint": [{"name": "left_elbow", "trajectory": [{"kind": "quintic", "tf": 1.0, "to": 50.0}]}],
}


@pytest.mark.parametrize("name", sorted(bundled()))
def test_bundled_scenarios_validate(name):
    scn, path = load_scenario(name)
    assert scn.name == name == path.stem
    scenario_params(scn, path)  # wearer, load and overrides resolve


def test_paper_experiments_are_all_bundled():
    tables = [load_scenario(n)[0].paper.get("table") for n in bundled()]
    assert tables.count("table4") == 4 and tables.count("table6") == 4
    assert tables.count("discontinuity") == 4


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"duration_s": -1}, "duration_s: Input should be greater than 0"),
        ({"bogus": 1}, "bogus: unknown field"),
        (
            {"joint": [{"name": "left_knee", "trajectory": [{"to": 1.0}]}]},
            "unknown joint 'left_knee'",
        ),
        (
            {
                "joint": [
                    {"name": "left_elbow", "trajectory": [{"kind": "quintic", "to": float("nan")}]}
                ]
            },
            "to: Input should be a finite number",
        ),
        ({"joint": []}, "joint: List should have at least 1 item"),
    ],
)
def test_bad_scenarios_name_the_field(change, message):
    with pytest.raises(ConfigError, match=message):
        parse_scenario({**BASE, **change}, "bad.toml")


def test_bad_wearer_and_load_name_the_field():
    with pytest.raises(ConfigError, match=r"load\.mass_kg: Input should be greater than or equal"):
        scenario_params(parse_scenario({**BASE, "load": {"mass_kg": -2.0}}))
    with pytest.raises(ConfigError, match="unknown wearer preset 'giant'"):
        scenario_params(parse_scenario({**BASE, "wearer": "giant"}))
    with pytest.raises(ConfigError, match="regulator.nope: unknown parameter"):
        scenario_params(parse_scenario({**BASE, "overrides": {"regulator.nope": 1}}))


def test_presets_reach_the_parameters():
    params = scenario_params(parse_scenario({**BASE, "wearer": "subject3", "load": "tube_4kg"}))
    assert (params.wearer.height_m, params.wearer.mass_kg) == (1.79, 86.0)  # Table 8
    assert params.load.mass_kg == 4.0


def test_sweep_expands_every_combination():
    scn = parse_scenario(
        {
            **BASE,
            "sweep": {
                "load.mass_kg": [0.0, 2.0],
                "joint.left_elbow.gains.kp": [500.0, 900.0, 1200.0],
            },
        }
    )
    runs = list(expand_sweep(scn))
    assert len(runs) == 6
    masses = {scenario_params(r).load.mass_kg for r in runs}
    assert masses == {0.0, 2.0}
    assert {r.joint[0].gains["kp"] for r in runs} == {500.0, 900.0, 1200.0}
    assert len({r.name for r in runs}) == 6
