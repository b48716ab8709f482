import pytest

from replay import FAULT_IDS, ConfigError, class_index, custom_fault, fault_catalog, get_fault, parse_faults

# Table 2 of Pan, Qu & Peng (2022): id -> (rho, f_a, lambda, f_b)
TABLE_2 = {
    "F1": (1, 5, 1, 0), "F2": (0.8, 0, 1, 0), "F3": (0, 30, 1, 0), "F4": (0, 0, 1, 0),
    "F5": (1, 5, 1, 0.1), "F6": (1, 0, 1, 0.1), "F7": (1, 0, 0.8, 0), "F8": (1, 0, 0, 0.3),
    "F9": (1, 0, 0, 0), "F10": (1, 0, 1, 0),
}


def test_catalogue_matches_table_2():
    faults = fault_catalog()
    assert [f.id for f in faults] == [f"F{i}" for i in range(1, 11)] == list(FAULT_IDS)
    for f in faults:
        assert (f.rho, f.f_a, f.lam, f.f_b) == TABLE_2[f.id], f.id
        assert f.name and f.description
    assert [f.id for f in faults if f.is_normal] == ["F10"]
    assert get_fault("f3").slug == "actuator-stuck"
    assert get_fault("F5").slug == "actuator-sensor-offset"
    assert class_index("F1") == 0 and class_index("F10") == 9


def test_parse_faults():
    assert [f.id for f in parse_faults("all")] == list(FAULT_IDS)
    assert [f.id for f in parse_faults("F3, f1,F3")] == ["F3", "F1"]
    with pytest.raises(ConfigError, match="unknown fault id 'F11'"):
        parse_faults("F1,F11")


def test_custom_fault():
    f = custom_fault(rho=0.5, f_b=-0.2)
    assert f.id == "custom" and (f.rho, f.f_a, f.lam, f.f_b) == (0.5, 0.0, 1.0, -0.2)
    with pytest.raises(ConfigError):
        custom_fault(rho=float("nan"))
