"""Swapping components by scenario: the C plant, a vendor plant with other names and units, and
what a mis-described swap produces. Real FMUs only."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from quadrotor_cosim.system.engine import ConfigurationError, Master
from quadrotor_cosim.system.project import build_system, load_scenario, resolve

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
STATES = ("x", "vx", "y", "vy", "z", "vz", "phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot")
VENDOR_MAP = """
[components.plant.map]
thrust = "F_thrust"
tau_roll = "M_roll"
tau_pitch = "M_pitch"
tau_yaw = "M_yaw"
x = "pos_x"
vx = "vel_x"
y = "pos_y"
vy = "vel_y"
z = "pos_z"
vz = "vel_z"
phi = { name = "roll_deg", factor = 0.017453292519943295 }
phi_dot = { name = "roll_rate_deg", factor = 0.017453292519943295 }
theta = { name = "pitch_deg", factor = 0.017453292519943295 }
theta_dot = { name = "pitch_rate_deg", factor = 0.017453292519943295 }
psi = { name = "yaw_deg", factor = 0.017453292519943295 }
psi_dot = { name = "yaw_rate_deg", factor = 0.017453292519943295 }
"""


def _run(sc, stop=None):
    m = resolve(sc).master()     # contract names and units resolved once
    rows = []
    m.run(stop or sc.stop_time, rows.append)
    return m.record_names, np.array(rows)


def test_c_plant_swapped_by_scenario_matches_python_plant():
    names_py, py = _run(load_scenario(ROOT / "scenarios" / "default.toml"))
    names_c, c = _run(load_scenario(ROOT / "scenarios" / "swap_plant_c.toml"))
    assert names_py == names_c
    scale = np.maximum(np.max(np.abs(py[:, 1:]), axis=0), 1e-300)
    rel = np.max(np.abs(py[:, 1:] - c[:, 1:]), axis=0) / scale
    assert rel.max() < 1e-9, (names_py[int(np.argmax(rel))], rel.max())
    assert py[-1, 0] == 63.0


def _vendor_scenario(tmp_path, fixture_fmus, extra="", stop=5.0):
    p = tmp_path / "vendor.toml"
    p.write_text(f'extends = "{ROOT / "scenarios" / "default.toml"}"\nstop_time = {stop}\n'
                 f'[components.plant]\nfmu = "{fixture_fmus["FxVendorPlant"]}"\ndrop = ["w_*"]\n' + extra)
    return p


def test_vendor_plant_with_other_names_and_units_is_mapped_onto_the_contract(tmp_path, fixture_fmus):
    # reference: the project plant without process noise (the vendor plant has no w inputs)
    ref = tmp_path / "ref.toml"
    ref.write_text(f'extends = "{ROOT / "scenarios" / "default.toml"}"\nstop_time = 5.0\n'
                   '[parameters.disturbance]\nprocess_noise = false\n')
    names_a, a = _run(load_scenario(ref))
    sc = load_scenario(_vendor_scenario(tmp_path, fixture_fmus, VENDOR_MAP))
    names_b, b = _run(sc)
    assert len(sc.dropped) == 12 and all("plant.w_" in d for d in sc.dropped)
    # recorded under the contract's names; only the dropped noise columns are missing
    # the dropped noise connections, and the optional outputs (scenarios/default.toml) it lacks
    assert set(names_a) - set(names_b) == ({f"disturbance.w_{s}" for s in STATES}
                                           | {f"plant.rotor_speed_{i}" for i in range(1, 5)})
    ca = {n: i + 1 for i, n in enumerate(names_a)}
    cb = {n: i + 1 for i, n in enumerate(names_b)}
    for s in STATES:
        x, y = a[:, ca[f"plant.{s}"]], b[:, cb[f"plant.{s}"]]
        assert np.max(np.abs(x - y)) <= 1e-12 * max(1.0, np.max(np.abs(x))), s
    assert np.max(np.abs(b[:, cb["plant.phi"]])) > 1e-4   # angles really moved (deg -> rad used)


def test_swapped_plant_without_mapping_names_the_missing_variable(tmp_path, fixture_fmus):
    with pytest.raises(ConfigurationError, match=r"component 'plant' \(FxVendorPlant.fmu\) has no variable '(x|vx|thrust|tau_roll|phi)'"):
        Master(*build_system(load_scenario(_vendor_scenario(tmp_path, fixture_fmus))))


def test_mapping_to_a_misspelled_variable_suggests_the_right_one(tmp_path, fixture_fmus):
    bad = VENDOR_MAP.replace('thrust = "F_thrust"', 'thrust = "F_thrst"')
    with pytest.raises(ConfigurationError, match=r"has no variable 'F_thrst'; did you mean 'F_thrust'"):
        Master(*build_system(load_scenario(_vendor_scenario(tmp_path, fixture_fmus, bad))))


def test_mis_united_variable_is_rejected_with_the_needed_factor(tmp_path, fixture_fmus):
    bad = VENDOR_MAP.replace('phi = { name = "roll_deg", factor = 0.017453292519943295 }', 'phi = "roll_deg"')
    with pytest.raises(ConfigurationError,
                       match=r"plant\.phi -> sensor\.phi.*unit mismatch, plant\.roll_deg is in 'deg' and "
                             r"sensor\.phi is in 'rad'; the conversion needs factor=0\.017453292519943"):
        Master(*build_system(load_scenario(_vendor_scenario(tmp_path, fixture_fmus, bad))))


def test_drop_pattern_that_matches_nothing_is_an_error(tmp_path, fixture_fmus):
    p = _vendor_scenario(tmp_path, fixture_fmus, VENDOR_MAP)
    p.write_text(p.read_text().replace('drop = ["w_*"]', 'drop = ["w_*", "noise_*"]'))
    with pytest.raises(ConfigurationError, match=r"drop: 'noise_\*' matches no connected input of plant"):
        build_system(load_scenario(p))


def _nm_plant(tmp_path) -> Path:
    """The C plant as a vendor might ship it: its torques in a unit it writes 'Nm' and does not
    define (the real FMU, its modelDescription edited; the binary does not read units)."""
    import re
    import zipfile
    from quadrotor_cosim.system.build.library import ensure_built
    src = ensure_built(["QuadrotorC"])["QuadrotorC"]
    out = tmp_path / "NmPlant.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                text = re.sub(r'<Unit name="N\.m">.*?</Unit>\s*', "", text, flags=re.S)
                text = text.replace('unit="N.m"', 'unit="Nm"')
                assert 'unit="Nm"' in text and '<Unit name="N.m">' not in text
                data = text.encode()
            zout.writestr(item, data)
    return out


def test_a_unit_the_fmu_writes_as_Nm_is_declared_in_the_scenario(tmp_path):
    """Undeclared, 'Nm' is refused with the declaration that fixes it; declared as N.m (or by its
    SI exponents) the run equals the C plant's under its own units, bit for bit."""
    fmu = _nm_plant(tmp_path)
    base = f'extends = "{ROOT / "scenarios" / "swap_plant_c.toml"}"\nstop_time = 2.0\n[components.plant]\nfmu = "{fmu}"\n'
    bare = tmp_path / "bare.toml"
    bare.write_text(base)
    with pytest.raises(ConfigurationError, match=r"unit 'Nm' is not defined.*units = \{ Nm = "):
        resolve(load_scenario(bare)).master()
    ref = tmp_path / "ref.toml"
    ref.write_text(f'extends = "{ROOT / "scenarios" / "swap_plant_c.toml"}"\nstop_time = 2.0\n')
    names, want = _run(load_scenario(ref))
    for decl in ('units = { Nm = "N.m" }', "units = { Nm = { factor = 1.0, kg = 1, m = 2, s = -2 } }"):
        p = tmp_path / "declared.toml"
        p.write_text(base + decl + "\n")
        got_names, got = _run(load_scenario(p))
        assert got_names == names and np.array_equal(got, want)
    wrong = tmp_path / "wrong.toml"     # a declaration with another scale is a mismatch, named
    wrong.write_text(base + 'units = { Nm = "mN.m" }\n')
    with pytest.raises(ConfigurationError, match="conversion needs factor"):
        resolve(load_scenario(wrong)).master()
