"""Sensor: z = x + v (eq 51) with direct feedthrough, faults from their onset time, no NaN out.
Core model and the built FMU (fmpy FMU2Slave, steps of 0.01 s)."""
from __future__ import annotations

import math

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from quadrotor_cosim.components.common.interface import MEASURED_NAMES, MEASUREMENT_NOISE_NAMES, STATE_NAMES
from quadrotor_cosim.components.sensor.model import FaultSpecError, SensorModel, parse_faults
from helpers import Instance
from quadrotor_cosim.system.build.library import ensure_built

H = 0.01
MEAS = list(MEASURED_NAMES)
V_NAMES = list(MEASUREMENT_NOISE_NAMES)


def true_state(t):
    return [math.sin(t + i) + 0.1 * i for i in range(12)]


def noise(k):
    return [1e-3 * math.cos(7 * k + i) for i in range(12)]


# ---------------------------------------------------------------- FMU helpers
@pytest.fixture(scope="module")
def fmu_path():
    return str(ensure_built(["Sensor"])["Sensor"])


class Fmu(Instance):
    """The Sensor FMU (tests/helpers.py): true states and noise in, measurements out."""

    def __init__(self, path, **params):
        super().__init__(path, "sensor", params)

    def measure(self, x, v):
        self.set_real(list(STATE_NAMES) + V_NAMES, list(x) + list(v))
        return self.get_real(MEAS)

    def step(self):
        super().step(H)


def run(path, n, inputs=None, **params):
    """Master-like loop: set inputs at t_k, read z_k, doStep. Returns [(t_k, x_k, v_k, z_k)]."""
    fmu = Fmu(path, **params)
    out = []
    for k in range(n + 1):
        x, v = inputs(k, fmu.t) if inputs else (true_state(fmu.t), noise(k))
        out.append((fmu.t, x, v, fmu.measure(x, v)))
        if k < n:
            fmu.step()
    fmu.close()
    return out


# ---------------------------------------------------------------- interface
@pytest.mark.unit
def test_state_order_is_the_plant_contract():
    from quadrotor_cosim.components.plant.model import STATE_NAMES as PLANT_S
    assert STATE_NAMES == PLANT_S


@pytest.mark.fmu
def test_fmu_validates(fmu_path):
    assert validate_fmu(fmu_path) == []


@pytest.mark.fmu
def test_outputs_declare_direct_feedthrough(fmu_path):
    md = read_model_description(fmu_path)
    by_vr = {v.valueReference: v for v in md.modelVariables}
    outs = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert list(outs) == MEAS
    for s in STATE_NAMES:
        assert outs[s + "_meas"] == sorted([s, "v_" + s])
    assert len(by_vr) == len(md.modelVariables)


# ---------------------------------------------------------------- core
@pytest.mark.unit
def test_no_fault_is_true_plus_noise():
    m = SensorModel()
    for k in range(20):
        x, v = true_state(0.1 * k), noise(k)
        assert m.measure(0.1 * k, x, v) == [a + b for a, b in zip(x, v)]


@pytest.mark.unit
def test_parse_faults():
    assert parse_faults("bias", "x=0.5, phi=0.02@3", 1.0) == [(0, 0.5, 1.0), (6, 0.02, 3.0)]
    assert parse_faults("dropout", "vx@2 psi_dot", 0.5) == [(1, None, 2.0), (11, None, 0.5)]
    assert parse_faults("stuck", "", 0.0) == []
    for kind, text in (("bias", "q=1"), ("bias", "x"), ("dropout", "x=1"), ("scale", "x=abc"),
                       ("bias", "x=1, x=2"), ("stuck", "x=nan"), ("bias", "x=1@")):
        with pytest.raises(FaultSpecError):
            parse_faults(kind, text)


@pytest.mark.unit
def test_measure_is_pure_and_commit_holds():
    m = SensorModel({"dropout": [(2, None, 0.0)]})
    x, v = true_state(0.0), noise(0)
    first = m.measure(0.0, x, v)
    assert first == m.measure(0.0, x, v)  # repeated reads give the same value
    assert first[2] == 0.0                 # nothing held yet: 0.0
    m.commit([1.0 * i for i in range(12)])
    assert m.measure(0.0, x, v)[2] == 2.0


# ---------------------------------------------------------------- FMU behaviour
@pytest.mark.fmu
def test_fmu_passthrough(fmu_path):
    for t, x, v, z in run(fmu_path, 100):
        assert z == [a + b for a, b in zip(x, v)], t


def _check(rows, ch, before, after, onset):
    """z[ch] follows `before` for t < onset and `after` from onset on; others untouched."""
    n_after = 0
    for k, (t, x, v, z) in enumerate(rows):
        clean = [a + b for a, b in zip(x, v)]
        expect = after(k, t, x, v, rows) if t >= onset - 1e-9 else before(k, t, x, v, rows)
        assert z[ch] == pytest.approx(expect, rel=1e-15, abs=0.0), (t, z[ch], expect)
        for i in range(12):
            if i != ch:
                assert z[i] == clean[i]
        n_after += t >= onset - 1e-9
    assert 0 < n_after < len(rows)


def _clean(ch):
    return lambda k, t, x, v, rows: x[ch] + v[ch]


@pytest.mark.fmu
def test_fmu_bias_fault(fmu_path):
    ch = STATE_NAMES.index("phi")
    rows = run(fmu_path, 200, fault_bias="phi=0.05", fault_bias_onset=1.0)
    _check(rows, ch, _clean(ch), lambda k, t, x, v, r: x[ch] + v[ch] + 0.05, 1.0)


@pytest.mark.fmu
def test_fmu_scale_fault(fmu_path):
    ch = STATE_NAMES.index("vz")
    rows = run(fmu_path, 200, fault_scale="vz=1.2@0.5")
    _check(rows, ch, _clean(ch), lambda k, t, x, v, r: 1.2 * (x[ch] + v[ch]), 0.5)


@pytest.mark.fmu
def test_fmu_stuck_fault(fmu_path):
    ch = STATE_NAMES.index("theta_dot")
    rows = run(fmu_path, 200, fault_stuck="theta_dot=-0.3", fault_stuck_onset=1.23)
    _check(rows, ch, _clean(ch), lambda k, t, x, v, r: -0.3, 1.23)


@pytest.mark.fmu
def test_fmu_dropout_holds_last_value_before_onset(fmu_path):
    ch = STATE_NAMES.index("x")
    onset = 0.8
    rows = run(fmu_path, 200, fault_dropout="x", fault_dropout_onset=onset)
    k0 = next(k for k, r in enumerate(rows) if r[0] >= onset - 1e-9)
    last = rows[k0 - 1][1][ch] + rows[k0 - 1][2][ch]
    _check(rows, ch, _clean(ch), lambda k, t, x, v, r: last, onset)
    assert rows[k0][3][ch] != rows[k0][1][ch] + rows[k0][2][ch]  # really held, not passed through


@pytest.mark.fmu
def test_fmu_several_faults_per_entry_onsets(fmu_path):
    rows = run(fmu_path, 300, fault_bias="x=0.1@1, y=-0.2@2", fault_stuck="psi=0.7@0.5",
               fault_scale="x=2@1.5")
    ix, iy, ipsi = (STATE_NAMES.index(s) for s in ("x", "y", "psi"))
    for t, x, v, z in rows:
        zx = x[ix] + v[ix]
        if t >= 1.5 - 1e-9:
            zx = 2.0 * zx
        if t >= 1.0 - 1e-9:
            zx = zx + 0.1
        assert z[ix] == zx
        assert z[iy] == (x[iy] + v[iy] + (-0.2) if t >= 2.0 - 1e-9 else x[iy] + v[iy])
        assert z[ipsi] == (0.7 if t >= 0.5 - 1e-9 else x[ipsi] + v[ipsi])


@pytest.mark.fmu
def test_fmu_nan_input_gives_last_good_value(fmu_path):
    bad = {30, 31, 32, 77}

    def inputs(k, t):
        x, v = true_state(t), noise(k)
        if k in bad:
            x[4] = math.nan
            v[7] = math.inf
            x[0] = -math.inf
        return x, v

    rows = run(fmu_path, 120, inputs=inputs)
    for k, (t, x, v, z) in enumerate(rows):
        assert all(math.isfinite(zi) for zi in z), k
        if k in bad:
            prev = rows[29] if k < 40 else rows[76]
            for i in (0, 4, 7):
                assert z[i] == prev[1][i] + prev[2][i]
            assert z[1] == x[1] + v[1]
        else:
            assert z == [a + b for a, b in zip(x, v)]


@pytest.mark.fmu
def test_fmu_nan_at_start_gives_zero(fmu_path):
    rows = run(fmu_path, 3, inputs=lambda k, t: ([math.nan] * 12, [0.0] * 12))
    assert all(z == [0.0] * 12 for _, _, _, z in rows)


@pytest.mark.fmu
def test_fmu_output_reads_do_not_change_hold(fmu_path):
    """Reading outputs (even with other inputs set in between) must not touch the hold memory."""
    fmu = Fmu(fmu_path, fault_dropout="z", fault_dropout_onset=0.05)
    iz = STATE_NAMES.index("z")
    for k in range(5):
        fmu.measure(true_state(fmu.t), noise(k))
        fmu.step()
    # t = 0.05: dropout active, holds z_4 = value committed at t = 0.04
    held = true_state(0.04)[iz] + noise(4)[iz]
    for j in range(3):
        z = fmu.measure([100.0 + j] * 12, [0.0] * 12)
        assert z[iz] == pytest.approx(held, rel=1e-15)
        assert z[0] == 100.0 + j
    fmu.close()


@pytest.mark.fmu
def test_fmu_rejects_bad_fault_text(fmu_path):
    """Through a real master: initialisation stops with a message naming the parameter."""
    from quadrotor_cosim.system.engine import ComponentConfig, Master, SimulationError
    with pytest.raises(SimulationError, match=r"fault_bias"):
        Master([ComponentConfig("sensor", fmu_path, {"fault_bias": "altitude=3"})], []).run(0.02, lambda r: None)
