"""Why our Table 4 KF differs from the paper's: the steady-state bias of a random-walk KF whose
prediction misses a constant acceleration (eq 50-53), and what the paper's rate rows imply. All
of it is our analysis, not the paper's."""
from __future__ import annotations

import math

from quadrotor_cosim.components.common.interface import RATE_STATES as RATES
from quadrotor_cosim.system.quadrotor import statistics as st
from quadrotor_cosim.system.quadrotor.paper import SCALE, SEC42_ROTATIONAL_DISTURBANCE
from quadrotor_cosim.system.quadrotor.paper import TABLE3 as PAPER_TABLE3
from quadrotor_cosim.system.quadrotor.paper import TABLE4 as PAPER_TABLE4

from .experiments import ANGULAR_RATES, TABLE4_SCALE, est


def kf_gain(q_over_r: float = 1.0) -> float:
    """Steady-state gain of a scalar random-walk KF (A = C = 1, eq 50-53) with q/r = rho:
    P-/r = (rho + sqrt(rho^2 + 4 rho)) / 2, K = P- / (P- + r)."""
    p = (q_over_r + math.sqrt(q_over_r ** 2 + 4.0 * q_over_r)) / 2.0
    return p / (p + 1.0)


def kf_bias(d: float, dt: float = 0.01, q_over_r: float = 1.0) -> float:
    """Steady-state bias of that KF whose prediction misses a constant acceleration d:
    e = (1 - K) d dt / K (K = 0.618 for q = r)."""
    K = kf_gain(q_over_r)
    return (1.0 - K) * d * dt / K


def d_for_bias(bias: float, dt: float = 0.01, q_over_r: float = 1.0) -> float:
    """The constant acceleration d whose kf_bias is ``bias``."""
    K = kf_gain(q_over_r)
    return bias * K / ((1.0 - K) * dt)


def q_over_r_for_bias(bias: float, d: float, dt: float = 0.01) -> float:
    """The q/r at which kf_bias(d) equals ``bias``: K = d dt / (bias + d dt), rho = p^2/(p + 1)
    with p = K / (1 - K)."""
    K = d * dt / (bias + d * dt)
    p = K / (1.0 - K)
    return p * p / (p + 1.0)


def bias_part(rmse: float, random_rmse: float) -> float:
    """The bias part of an RMSE whose random part (noise only, Table 3) is random_rmse."""
    return math.sqrt(max(rmse ** 2 - random_rmse ** 2, 0.0))


def table4_hypotheses(data) -> dict:
    """Why our Table 4 KF differs from the paper's: per row, the disturbance scale at which our
    KF's bias would match the paper's (if the bias grows linearly with the disturbance), the d
    the paper's rate rows imply (random part removed), and the q/r that fits them at x4."""
    rows = {}
    for s in RATES:
        ours4 = st.mean_ci(est(data, "table4", "kf", s))["mean"]
        ours3 = st.mean_ci(est(data, "table3", "kf", s))["mean"]
        b_ours = bias_part(ours4, ours3)
        b_paper = bias_part(PAPER_TABLE4["kf"][s], PAPER_TABLE3[s])
        row = {"ours_x4": ours4, "ours_nominal": ours3, "ours_bias": b_ours,
               "paper_x4": PAPER_TABLE4["kf"][s], "paper_nominal": PAPER_TABLE3[s], "paper_bias": b_paper,
               "fitting_scale": TABLE4_SCALE * b_paper / b_ours if b_ours > 0 else math.nan}
        if s in ANGULAR_RATES:
            # psi's disturbance is 0.4 sin t: the RMS of its bias is the amplitude's / sqrt(2)
            rms = 1.0 / math.sqrt(2.0) if s == "psi_dot" else 1.0
            d = d_for_bias(b_paper * SCALE) / rms
            row.update(paper_d=d, paper_scale=d / SEC42_ROTATIONAL_DISTURBANCE,
                       predicted_bias_x4=kf_bias(TABLE4_SCALE * SEC42_ROTATIONAL_DISTURBANCE) * rms / SCALE,
                       q_over_r_at_x4=q_over_r_for_bias(b_paper * SCALE / rms,
                                                         TABLE4_SCALE * SEC42_ROTATIONAL_DISTURBANCE))
        rows[s] = row
    return rows
