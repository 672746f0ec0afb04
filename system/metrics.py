"""Metrics of a quadrotor run, computed from results.csv (the application layer).

Column names are ``component.variable``. Component names default to those of
``system/quadrotor.ssd`` and can be changed in a scenario's ``[metrics]`` table:

    [metrics]
    transient = 10.0        # s; the "after transient" figures start here
    plant = "plant"
    trajectory = "trajectory"
    filter = "filter"
    controller = "controller"

* ``tracking_rmse`` {x, y, z, psi}: true state against reference, whole run;
  ``tracking_rmse_after_transient`` from ``transient`` on; ``tracking_final_error``.
* ``estimation_rmse`` {12 states}: filter estimate against true state, whole run
  (present when a filter is in the loop).
* ``control_total_variation`` {thrust, tau_roll, tau_pitch, tau_yaw}: sum of
  absolute step-to-step changes (the chattering measure of the paper's Fig 5).
* ``peaks``: max |input| and max |phi|, |theta| (Remarks 6 and 7).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

STATES = ("x", "vx", "y", "vy", "z", "vz", "phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot")
TRACKED = {"x": "x_d", "y": "y_d", "z": "z_d", "psi": "psi_d"}
CONTROLS = ("thrust", "tau_roll", "tau_pitch", "tau_yaw")
METRIC_KEYS = {"transient", "plant", "trajectory", "filter", "controller"}


def settings(spec: dict | None) -> dict:
    spec = dict(spec or {})
    bad = set(spec) - METRIC_KEYS
    if bad:
        from system.scenario import ScenarioError
        raise ScenarioError(f"[metrics]: unknown keys {sorted(bad)}; valid: {sorted(METRIC_KEYS)}")
    return {"transient": float(spec.get("transient", 10.0)), "plant": spec.get("plant", "plant"),
            "trajectory": spec.get("trajectory", "trajectory"), "filter": spec.get("filter", "filter"),
            "controller": spec.get("controller", "controller")}


def _rmse(a: np.ndarray):
    """RMSE, or None when there is no sample (e.g. a run shorter than the transient)."""
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else None


def compute(columns: list[str], data: np.ndarray, spec: dict | None = None) -> dict:
    s = settings(spec)
    col = {c: i for i, c in enumerate(columns)}
    t = data[:, col["time"]]
    after = t >= s["transient"] - 1e-12
    out: dict = {"transient_s": s["transient"]}
    P, T, F, C = s["plant"], s["trajectory"], s["filter"], s["controller"]
    tr, tr_after, final = {}, {}, {}
    for state, ref in TRACKED.items():
        a, b = f"{P}.{state}", f"{T}.{ref}"
        if a in col and b in col:
            err = data[:, col[a]] - data[:, col[b]]
            tr[state] = _rmse(err)
            tr_after[state] = _rmse(err[after])
            final[state] = float(abs(err[-1]))
    if tr:
        out["tracking_rmse"] = tr
        out["tracking_rmse_after_transient"] = tr_after
        out["tracking_final_error"] = final
        pos = [f"{P}.{k}" for k in ("x", "y", "z")]
        ref = [f"{T}.{k}" for k in ("x_d", "y_d", "z_d")]
        if all(c in col for c in pos + ref):
            d = np.stack([data[:, col[a]] - data[:, col[b]] for a, b in zip(pos, ref)])
            out["tracking_position_error_final_m"] = float(np.linalg.norm(d[:, -1]))
            out["tracking_position_rmse_m"] = float(np.sqrt(np.mean(np.sum(d ** 2, axis=0))))
    est = {}
    for state in STATES:
        a, b = f"{F}.{state}", f"{P}.{state}"
        if a in col and b in col:
            est[state] = _rmse(data[:, col[a]] - data[:, col[b]])
    if est:
        out["estimation_rmse"] = est
    tv, peaks = {}, {}
    for u in CONTROLS:
        c = f"{C}.{u}"
        if c in col:
            tv[u] = float(np.sum(np.abs(np.diff(data[:, col[c]]))))
            peaks[u] = float(np.max(np.abs(data[:, col[c]])))
    if tv:
        out["control_total_variation"] = tv
    for ang in ("phi", "theta"):
        c = f"{P}.{ang}"
        if c in col:
            peaks[ang] = float(np.max(np.abs(data[:, col[c]])))
    if peaks:
        out["peaks"] = peaks
    return out


def compute_from_csv(path: Path, scenario=None) -> dict:
    from system.results import read_csv
    columns, data = read_csv(path)
    return compute(columns, data, getattr(scenario, "metrics", None))
