"""Parameter file: Table 1 exactly, complete, vector layout, and bad files refused with clear messages."""

import json
from dataclasses import fields

import pytest

from heliid.errors import ParameterError
from heliid.model import params as P
from heliid.model.params import PARAM_NAMES, HelicopterParams, param_sources, param_units

TABLE_1 = {"mass": 7.6, "Jx": 0.19, "Jy": 0.46, "Jz": 0.31, "g": 9.81, "lock_number": 1.131,
           "omega_mr": 175.2, "R_mr": 0.82, "k_lat": 0.53, "k_lon": 0.54, "k_col": 3.77, "c_mr": 0.06,
           "b_mr": 2.0, "I_beta": 0.0913}
ERRATA = {"a_mr": 5.5, "cd0_mr": 0.015, "e_mr": 0.0, "k_beta": 54.0, "l_hg": 0.25, "R_tr": 0.135,
          "c_tr": 0.031, "n_tr": 4.66, "l_tr": 0.96, "h_tr": 0.085, "S_fx": 0.11, "S_fy": 0.25, "S_fz": 0.17,
          "rho": 1.225, "servo_wn": 38.0, "servo_zeta": 0.5}


def test_paper_values_are_table_1_and_errata():
    p = HelicopterParams.paper()
    for k, v in {**TABLE_1, **ERRATA}.items():
        assert getattr(p, k) == v, k
    assert p.rotor_sense == 1 and p.servo_order == 2 and p.speed_flapping is True


def test_every_parameter_has_unit_and_source():
    units, sources = param_units(), param_sources()
    assert set(sources) == set(PARAM_NAMES)
    assert all(units[k] and sources[k].strip() for k in PARAM_NAMES)
    for k in TABLE_1:
        assert sources[k].startswith("Table 1")


def test_index_constants_match_field_order():
    vec = HelicopterParams.paper().to_vector()
    names = [f.name for f in fields(HelicopterParams)]
    expected = {"P_MASS": "mass", "P_JXZ": "Jxz", "P_OMEGA": "omega_mr", "P_R": "R_mr", "P_IBETA": "I_beta",
                "P_A": "a_mr", "P_LHG": "l_hg", "P_HTR": "h_tr", "P_RHO": "rho", "P_SERVO_ZETA": "servo_zeta",
                "P_KPED": "k_ped", "P_SERVO_ORDER": "servo_order", "P_COL_MAX": "servo_col_max",
                "P_COL_RATE": "servo_col_rate_max", "P_SPEED_FLAP": "speed_flapping", "P_GE_SCALE": "ge_scale",
                "P_SKID_VEPS": "skid_v_eps", "P_SENSE": "rotor_sense"}
    for const, name in expected.items():
        assert names[getattr(P, const)] == name, const
    assert len(vec) == len(names) == P.P_SENSE + 1


def test_roundtrip_toml_and_json(tmp_path):
    p = HelicopterParams.paper().replace(mass=8.0, rotor_sense=-1)
    f = tmp_path / "mine.toml"
    f.write_text(p.to_toml())
    assert HelicopterParams.from_file(f) == p
    j = tmp_path / "mine.json"
    j.write_text(json.dumps(p.to_dict()))
    assert HelicopterParams.from_file(j) == p


def _write(tmp_path, d, name="bad.json"):
    f = tmp_path / name
    f.write_text(json.dumps(d))
    return f


@pytest.mark.parametrize("key,value,words", [
    ("mass", -7.6, "must be positive"),
    ("omega_mr", 0.0, "must be positive"),
    ("rho", float("nan"), None),
    ("rotor_sense", 0, "must be one of"),
    ("e_mr", 0.5, "below 3R/8"),
    ("servo_col_min", 0.2, "must be below servo_col_max"),
    ("mass", "heavy", "must be a number"),
])
def test_non_physical_values_refused(tmp_path, key, value, words):
    d = HelicopterParams.paper().to_dict()
    d[key] = value
    f = _write(tmp_path, d)
    text = json.dumps(d)
    if "NaN" in text:  # JSON has no NaN literal we accept: write TOML instead
        f = tmp_path / "bad.toml"
        f.write_text(HelicopterParams.paper().to_toml().replace('rho = { value = 1.225', 'rho = { value = nan'))
    with pytest.raises(ParameterError) as e:
        HelicopterParams.from_file(f)
    msg = str(e.value)
    assert "\n" not in msg and str(f) in msg and key in msg
    if words:
        assert words in msg


def test_unknown_and_missing_keys(tmp_path):
    d = HelicopterParams.paper().to_dict()
    d["masss"] = 1.0
    with pytest.raises(ParameterError, match=r"unknown parameter.*'masss'.*did you mean 'mass'"):
        HelicopterParams.from_file(_write(tmp_path, d))
    d = HelicopterParams.paper().to_dict()
    del d["k_beta"]
    with pytest.raises(ParameterError, match=r"bad.json: key k_beta: missing parameter"):
        HelicopterParams.from_file(_write(tmp_path, d))


def test_wrong_unit_and_unparsable(tmp_path):
    text = HelicopterParams.paper().to_toml().replace('R_mr = { value = 0.82, unit = "m"',
                                                      'R_mr = { value = 82.0, unit = "cm"')
    f = tmp_path / "u.toml"
    f.write_text(text)
    with pytest.raises(ParameterError, match="key R_mr: unit is 'cm', expected 'm'"):
        HelicopterParams.from_file(f)
    f.write_text("mass = = 3")
    with pytest.raises(ParameterError, match="cannot parse"):
        HelicopterParams.from_file(f)
    with pytest.raises(ParameterError, match="no such parameter file"):
        HelicopterParams.from_file(tmp_path / "absent.toml")


def test_replace_validates():
    p = HelicopterParams.paper()
    assert p.replace(k_beta=300.0).k_beta == 300.0 and p.k_beta == 54.0
    with pytest.raises(ParameterError, match="key mass"):
        p.replace(mass=-1)
    with pytest.raises(ParameterError, match="unknown"):
        p.replace(nope=1)
