"""The filters against independent peers (issue 25 item 7), on the same model and data:

* the Kalman filter (``DiagonalFilter``, adaptive=False: eq 49-55, Joseph form) against FilterPy's
  ``filterpy.kalman.KalmanFilter`` with F = I12, B = dt I12, H = I12 and eq 48's input u (the
  posterior's rates for the position and angle rows, the commanded accelerations for the rate
  rows): the prior and the posterior, state and covariance, to round-off, on every step;
* the ASIF with the variable boundary (docs/filter.md) against Stone Soup's
  ``SlidingInnovationUpdater`` (the fixed-width SIF of Gadsden & Al-Shabi 2020) with the width
  rho_fixed: on every channel and step where the fixed layer is active, the posterior (state and
  variance) and the gain are the SIF's; where it is not, the gain is the KF's (and above the SIF's).

The data: the default scenario's recorded filter inputs (tests/fixtures/filter_closed_loop_inputs.npy:
the take-off transient, where the ASIF's vx channel leaves the KF's) and a random walk with
outliers and a ramp bias that drives channels into and through the layer.
"""
from __future__ import annotations

import datetime
import math
from pathlib import Path

import numpy as np
import pytest

from quadrotor_cosim.components.filter.model import N, DiagonalFilter

pytestmark = pytest.mark.unit

filterpy_kalman = pytest.importorskip("filterpy.kalman", reason="FilterPy is a test-extra dependency")
pytest.importorskip("stonesoup", reason="Stone Soup is a test-extra dependency")

FIXTURE = Path(__file__).parent / "fixtures" / "filter_closed_loop_inputs.npy"
DT = 0.01
Q_SCENARIO = (1e-6, 1e-5, 1e-6, 1e-5, 1e-6, 1e-5, 1e-7, 1e-6, 1e-7, 1e-6, 1e-7, 1e-6)   # scenarios/default.toml
RTOL = 1e-12      # round-off: the two compute the same gains in another order (matrix inverse, products)


def eq48_input(x_post, acc) -> np.ndarray:
    """u_k of eq 48: the posterior's rates on the position and angle rows, acc_cmd on the rate rows."""
    x = np.asarray(x_post, dtype=float).ravel()
    return np.array([x[1], acc[0], x[3], acc[1], x[5], acc[2], x[7], acc[3], x[9], acc[4], x[11], acc[5]])


def closed_loop_data():
    data = np.load(FIXTURE)
    return data[:, :N], data[:, N:N + 6]


def random_data(seed: int, steps: int = 1500):
    """A random walk measured with noise, with outliers (10-60 sigma) and a ramp bias on some rows."""
    rng = np.random.default_rng(seed)
    Q = np.array(Q_SCENARIO) * rng.uniform(0.3, 3.0, N)
    R = np.array(Q_SCENARIO) * rng.uniform(0.3, 3.0, N)
    truth = np.cumsum(rng.normal(0.0, np.sqrt(Q), (steps, N)), axis=0)
    z = truth + rng.normal(0.0, np.sqrt(R), (steps, N))
    hit = rng.random((steps, N)) < 0.02
    z[hit] += rng.choice([-1.0, 1.0], hit.sum()) * rng.uniform(10, 60, hit.sum()) * np.sqrt(np.broadcast_to(R, z.shape)[hit])
    z[steps // 2:, 1] += np.linspace(0.0, 0.5, steps - steps // 2)   # an unmodelled drift on vx
    acc = rng.normal(0.0, 0.5, (steps, 6))
    return tuple(Q), tuple(R), z, acc


def _close(a, b, scale):
    np.testing.assert_allclose(np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel(),
                               rtol=RTOL, atol=RTOL * scale)


def run_against_filterpy(Q, R, z, acc, P0=None):
    ours = DiagonalFilter(Q=Q, R=R, P0=P0 or Q, adaptive=False)
    kf = filterpy_kalman.KalmanFilter(dim_x=N, dim_z=N, dim_u=N)
    kf.F = np.eye(N)
    kf.H = np.eye(N)
    kf.B = DT * np.eye(N)
    kf.Q = np.diag(Q)
    kf.R = np.diag(R)
    kf.x = np.zeros((N, 1))
    kf.P = np.diag(P0 or Q)
    sx = np.sqrt(np.array(R))
    for k in range(len(z)):
        _close(kf.x, ours.x, sx.max())                      # the prior at t_k
        _close(np.diag(kf.P), ours.P, max(ours.P))
        post = ours.update(z[k])
        kf.update(z[k].reshape(-1, 1))
        _close(kf.x, post.x, sx.max())                      # the posterior (eq 53, 54)
        _close(np.diag(kf.P), post.P, max(post.P))
        _close(np.diag(kf.K), post.gain, 1.0)
        assert np.max(np.abs(kf.P - np.diag(np.diag(kf.P)))) == 0.0   # P stays diagonal (docs/filter.md)
        ours.predict(post, acc[k], DT)
        kf.predict(u=eq48_input(kf.x, acc[k]).reshape(-1, 1))
    return len(z)


def test_kf_equals_filterpy_on_the_closed_loop_inputs():
    z, acc = closed_loop_data()
    assert run_against_filterpy(Q_SCENARIO, Q_SCENARIO, z, acc) == len(z) >= 600


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_kf_equals_filterpy_on_random_data_with_outliers(seed):
    Q, R, z, acc = random_data(seed)
    assert run_against_filterpy(Q, R, z, acc, P0=tuple(10 * q for q in Q)) == len(z)


def sif_update(x_prior, P_prior, z, R, width, channels):
    """Stone Soup's SIF update of the ``channels`` (a measurement model mapping them), the width
    of each: (posterior state, posterior covariance, gain) as Stone Soup returns them."""
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.types.detection import Detection
    from stonesoup.types.hypothesis import SingleHypothesis
    from stonesoup.types.prediction import GaussianStatePrediction
    from stonesoup.updater.slidinginnovation import SlidingInnovationUpdater
    t = datetime.datetime(2026, 1, 1)
    ch = list(channels)
    model = LinearGaussian(ndim_state=N, mapping=ch, noise_covar=np.diag([R[i] for i in ch]))
    updater = SlidingInnovationUpdater(measurement_model=model, layer_width=np.array([width[i] for i in ch]))
    prediction = GaussianStatePrediction(np.array(x_prior, dtype=float).reshape(-1, 1), np.diag(P_prior), timestamp=t)
    detection = Detection(np.array([z[i] for i in ch], dtype=float).reshape(-1, 1), timestamp=t, measurement_model=model)
    hypothesis = SingleHypothesis(prediction, detection)
    post = updater.update(hypothesis)                   # sets the hypothesis' measurement prediction
    _, gain = updater._posterior_covariance(hypothesis)  # the gain it used (Stone Soup returns it there)
    return np.asarray(post.state_vector, dtype=float).ravel(), np.asarray(post.covar, dtype=float), gain


def run_against_stonesoup(Q, R, z, acc, P0=None):
    """Every step: the channels where our variable-boundary gain is on the fixed layer, against
    Stone Soup's SIF with width rho_fixed; the others against the KF gain. Returns the number of
    active channel-steps and of those saturated (gain 1)."""
    ours = DiagonalFilter(Q=Q, R=R, P0=P0 or Q, adaptive=True, rule="variable_boundary")
    active = saturated = 0
    sx = math.sqrt(max(R))
    for k in range(len(z)):
        post = ours.update(z[k])
        on = [i for i in range(N) if post.switched[i]]
        for i in range(N):
            kf_gain = ours.P[i] / (ours.P[i] + R[i])
            sif_gain = min(1.0, abs(z[k][i] - ours.x[i]) / ours.rho_fixed[i])
            if post.switched[i]:
                assert post.gain[i] == pytest.approx(sif_gain, rel=RTOL) and sif_gain > kf_gain
            else:
                assert post.gain[i] == kf_gain and sif_gain <= kf_gain   # the KF gain floors the SIF's
        if on:
            x_sif, P_sif, gain = sif_update(ours.x, ours.P, z[k], R, ours.rho_fixed, on)
            for j, i in enumerate(on):
                _close(x_sif[i], post.x[i], sx)
                _close(P_sif[i, i], post.P[i], max(post.P[i], R[i]))
                _close(gain[i, j], post.gain[i], 1.0)
            active += len(on)
            saturated += sum(post.gain[i] == 1.0 for i in on)
        ours.predict(post, acc[k], DT)
    return active, saturated


def test_asif_on_its_fixed_layer_equals_stonesoup_sif_on_the_closed_loop_inputs():
    z, acc = closed_loop_data()
    active, _ = run_against_stonesoup(Q_SCENARIO, Q_SCENARIO, z, acc)
    assert active >= 10     # the take-off transient puts vx on the layer (docs/filter.md)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_asif_on_its_fixed_layer_equals_stonesoup_sif_on_random_data(seed):
    Q, R, z, acc = random_data(seed)
    active, saturated = run_against_stonesoup(Q, R, z, acc)
    assert active >= 100 and 0 < saturated < active   # both parts of the layer: proportional and saturated
