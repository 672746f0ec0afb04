"""The report's experiments: which scenario file runs each compared side, their labels, and the
runs' metrics by seed (``collect``, ``series``)."""
from __future__ import annotations

import math

from quadrotor_cosim.components.common.interface import RATE_STATES as RATES
from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.components.common.interface import TRANSLATION_AXES
from quadrotor_cosim.components.controller.model import XI_D_DOT_READINGS
from quadrotor_cosim.system.project import SCENARIOS
from quadrotor_cosim.system.quadrotor import statistics as st
from quadrotor_cosim.system.quadrotor.paper import SCALE

SEEDS_DEFAULT = 20
TABLE4_SCALE = 4.0           # Sec 4.2: Table 4 runs the disturbances x4
TRACKING_LIMIT_M = 0.05      # our own: "tracks the helix" = final position error below 5 cm
AXES = ("x", "y", "z", "psi")
TORQUES = ("tau_roll", "tau_pitch")   # the paper's U2, U3 (Fig 5 text)
INPUTS = ("thrust", "tau_roll", "tau_pitch", "tau_yaw")
ANGULAR_RATES = RATES[len(TRANSLATION_AXES):]   # phi_dot, theta_dot, psi_dot
VELOCITIES = RATES[:len(TRANSLATION_AXES)]      # vx, vy, vz

# experiment key -> {variant: scenario file}
EXPERIMENTS = {
    "noise": {"bioinspired": "default.toml", "conventional": "helix_noise_conventional.toml"},
    "noise_filtered": {"bioinspired": "helix_noise_xi_d_filtered.toml",
                       "conventional": "helix_noise_xi_d_filtered_conventional.toml"},
    "noise_dropped": {"bioinspired": "table2_literal.toml",
                      "conventional": "helix_noise_xi_d_dropped_conventional.toml"},
    "disturbance": {"bioinspired": "helix_disturbance_bioinspired.toml",
                    "conventional": "helix_disturbance_conventional.toml"},
    "large_initial_error": {"bioinspired": "large_initial_error_bioinspired.toml",
                            "conventional": "large_initial_error_conventional.toml"},
    "table3": {"asif": "estimation_nominal_asif.toml", "asif_switching": "estimation_nominal_asif_switching.toml",
               "kf": "estimation_nominal_kf.toml"},
    "table4": {"asif": "estimation_disturbance_x4_asif.toml",
               "asif_switching": "estimation_disturbance_x4_asif_switching.toml",
               "kf": "estimation_disturbance_x4_kf.toml"},
    "mass_error": {"asif": "estimation_mass_error_asif.toml",
                   "asif_switching": "estimation_mass_error_asif_switching.toml",
                   "kf": "estimation_mass_error_kf.toml"},
    "literal_qr": {"asif": "estimation_nominal_literal_qr_asif.toml", "kf": "estimation_nominal_literal_qr_kf.toml"},
}
# eq 36 readings of xi_d_dot (controller parameter xi_d_dot) -> the helix-under-noise experiment
READING_EXPERIMENT = dict(zip(XI_D_DOT_READINGS, ("noise", "noise_filtered", "noise_dropped")))
READING_LABEL = {"difference": "backward difference (default; eq 36 as written)",
                 "filtered": "dirty derivative, 0.1 s (our option, not in the paper)",
                 "dropped": "xi_d_dot dropped (non-paper reading)"}
FILTER_LABEL = {"asif": "ASIF (variable boundary)", "asif_switching": "ASIF (switching rule, alternative)",
                "kf": "KF"}


def scenario_files() -> dict:
    """{scenario name: path} of every experiment (name = file stem)."""
    return {f[:-5]: SCENARIOS / f for d in EXPERIMENTS.values() for f in d.values()}


def experiment_jobs(seeds) -> dict:
    """{scenario name: statistics.Job} of every experiment, each on ``seeds``."""
    return st.jobs_of(scenario_files(), seeds)


def collect(raw: dict, seeds: list[int]) -> dict:
    """{exp: {variant: [flat metrics or None per seed]}} from run_seeds' output."""
    return {exp: {var: [raw[f[:-5]].get(s) for s in seeds] for var, f in d.items()}
            for exp, d in EXPERIMENTS.items()}


def series(data, exp, var, key, scale=1.0, partial=False, missing=math.nan) -> list[float]:
    """One metric over the seeds; a failed or (unless partial) incomplete run gives ``missing``."""
    out = []
    for m in data[exp][var]:
        if m is None or (not partial and m.get("completed", 1.0) == 0.0) or key not in m:
            out.append(missing)
        else:
            out.append(m[key] / scale)
    return out


def completed(data, exp, var) -> int:
    return sum(1 for m in data[exp][var] if m is not None and m.get("completed", 1.0) == 1.0)


def est(data, exp, var, s):
    """Estimation RMSE of state s over the seeds, in the tables' unit (x1e-4)."""
    return series(data, exp, var, f"estimation_rmse.{s}", SCALE)


def noise_sigma(scenario: str) -> dict:
    """{state: sqrt(R)} of the filter of a scenario file (its [parameters.filter] R_<state>)."""
    from quadrotor_cosim.system.project import load_scenario
    filt = load_scenario(SCENARIOS / scenario).data.get("parameters", {}).get("filter", {})
    missing = [s for s in STATES if f"R_{s}" not in filt]
    if missing:
        raise ValueError(f"scenarios/{scenario}: [parameters.filter] sets no R_{missing[0]}")
    return {s: math.sqrt(filt[f"R_{s}"]) for s in STATES}


def normalised_rmse(metrics: list, sigma: dict) -> list[float]:
    """Per seed the noise-normalised estimation RMSE over the 12 states,
    sqrt(mean_s (RMSE_s / sqrt(R_s))^2): each state's error in units of its own measurement
    noise, pooled (our aggregate for "more accurate state estimates"); NaN for a failed run."""
    out = []
    for m in metrics:
        if m is None or m.get("completed", 1.0) == 0.0 or any(f"estimation_rmse.{s}" not in m for s in STATES):
            out.append(math.nan)
        else:
            out.append(math.sqrt(math.fsum((m[f"estimation_rmse.{s}"] / sigma[s]) ** 2 for s in STATES) / len(STATES)))
    return out


def position_rmse_after_transient(metrics: list) -> list[float]:
    """Per seed sqrt(rx^2 + ry^2 + rz^2) of the per-axis RMSEs after the transient: the RMSE of the
    3-D position error over those samples (the per-axis means share one denominator)."""
    keys = [f"tracking_rmse_after_transient.{a}" for a in ("x", "y", "z")]
    return [math.nan if m is None or m.get("completed", 1.0) == 0.0 or any(k not in m for k in keys)
            else math.sqrt(math.fsum(m[k] ** 2 for k in keys)) for m in metrics]

