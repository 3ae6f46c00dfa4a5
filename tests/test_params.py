"""The parameter tree: every field has a unit and a source, the shipped file is in sync."""

import re
import subprocess
import sys
import tomllib

import pytest
from pydantic import BaseModel

from upes_twin.errors import ConfigError
from upes_twin.params import DEFAULT_PARAMS_FILE, TwinParams, load_params, to_toml, with_overrides


def test_shipped_parameter_file_is_generated_from_the_defaults():
    assert DEFAULT_PARAMS_FILE.read_text() == to_toml(), "run: upes-twin params --out " + str(
        DEFAULT_PARAMS_FILE
    )


def test_shipped_file_loads_to_the_defaults():
    assert load_params(DEFAULT_PARAMS_FILE) == TwinParams()


def _fields(model: BaseModel, path: str):
    for name, field in type(model).model_fields.items():
        value = getattr(model, name)
        if isinstance(value, BaseModel):
            yield from _fields(value, f"{path}.{name}")
        else:
            yield f"{path}.{name}", field.description or ""


def test_every_field_states_a_unit_and_a_source():
    params = TwinParams()
    for section in TwinParams.model_fields:
        for where, text in _fields(getattr(params, section), section):
            if where.endswith(".members"):
                continue  # documented by its group's description (checked below in the file)
            assert re.search(r"\[[^\]]+\]", text), f"{where}: no unit in {text!r}"
            assert "source:" in text, f"{where}: no source in {text!r}"


def test_partial_file_keeps_the_other_defaults(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("[regulator]\nzeta = 0.6\n[load]\nmass_kg = 2.0\n")
    params = load_params(path)
    assert params.regulator.zeta == 0.6 and params.load.mass_kg == 2.0
    assert params.pma == TwinParams().pma


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("[regulator]\nzeta = nan\n", "regulator.zeta: Input should be a finite number"),
        ("[load]\nmass_kg = -1.0\n", "load.mass_kg: Input should be greater than or equal to 0"),
        ("[regulator]\nomega = 3.0\n", "regulator.omega: unknown field"),
        ("[simulation]\nphysics_dt_s = 0.001\ncontrol_dt_s = 0.0025\n", "whole multiple"),
        ('wearer = "nobody"\n', "unknown wearer preset 'nobody'"),
    ],
)
def test_bad_values_are_refused_naming_file_and_field(tmp_path, body, message):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(ConfigError, match=message) as err:
        load_params(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_missing_file_and_unknown_override():
    with pytest.raises(ConfigError, match="file not found"):
        load_params("/nonexistent/params.toml")
    with pytest.raises(ConfigError, match="pma.nothing: unknown parameter"):
        with_overrides(TwinParams(), {"pma.nothing": 1.0})


def test_generated_file_is_valid_toml_with_every_section():
    data = tomllib.loads(to_toml())
    assert set(data) == set(TwinParams.model_fields)


def _value_comments(text: str) -> list[tuple[str, str]]:
    """(value line, the comments it is documented by) for every `key = value` of a TOML file:
    the comment block above it, or, for the further keys of a table, the table's comment block."""
    out, block, fresh = [], [], True
    for line in text.splitlines():
        if line.startswith("#"):
            block = block + [line] if fresh else [line]
            fresh = True
        elif line.startswith("["):
            block, fresh = [], True
        elif " = " in line and not line.startswith(" "):
            out.append((line, " ".join(block)))
            fresh = False
    return out


def test_every_generated_value_has_a_unit_and_a_source_and_no_foreign_reference():
    text = to_toml()
    values = _value_comments(text)
    assert len(values) > 80
    for line, comments in values:
        assert re.search(r"\[[^\]]+\]", comments), f"{line}: no [unit] in {comments!r}"
        assert "source:" in comments, f"{line}: no source in {comments!r}"
    assert not re.search(r"issue\s*#|/work/|\.\./shared|MODELING\.md", text)


def test_supply_modes_and_assist_are_sections_of_the_tree():
    text = to_toml()
    for header in ("[supply]", "[modes]", "[modes.presets]", "[assist]", "[assist.rule]"):
        assert f"\n{header}\n" in text
    data = tomllib.loads(text)
    assert data["supply"]["tank_fill_bar"] == 8.0  # paper Sec. 2 tank, see SupplyParams
    assert data["modes"]["presets"]["heavy"] == [260.0] * 4  # paper Eqs. 38-39 upper level
    assert data["assist"]["rule"]["cap_n"] == 260.0  # paper Tables 4 and 6


def test_overrides_reach_the_new_sections_and_the_old_paths_still_work():
    params = with_overrides(
        TwinParams(),
        {
            "regulator.zeta": 0.7,
            "load.mass_kg": 4.0,
            "supply.mode": "tank",
            "modes.transition_s": 5.0,
            "assist.rule.share": 0.3,
        },
    )
    assert params.regulator.zeta == 0.7 and params.load.mass_kg == 4.0
    assert params.supply.mode == "tank" and params.modes.transition_s == 5.0
    assert params.assist.rule.share == 0.3
    with pytest.raises(ConfigError, match="modes: .*initial_mode 'turbo' is not a preset"):
        with_overrides(TwinParams(), {"modes.initial_mode": "turbo"})


def test_params_does_not_import_model_building():
    """The tree offers the load presets without importing MuJoCo model building."""
    code = (
        "import sys, upes_twin.params; "
        "print(any(m in sys.modules for m in ('upes_twin.plant.model', 'upes_twin.plant.twin')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
