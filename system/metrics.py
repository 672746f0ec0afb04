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


def needed_columns(columns: list[str], spec: dict | None = None) -> list[str]:
    """The columns the metrics read (a long run's CSV has many more)."""
    s = settings(spec)
    P, T, F, C = s["plant"], s["trajectory"], s["filter"], s["controller"]
    want = {"time"} | {f"{P}.{k}" for k in STATES} | {f"{T}.{r}" for r in TRACKED.values()} \
        | {f"{F}.{k}" for k in STATES} | {f"{C}.{u}" for u in CONTROLS}
    return [c for c in columns if c in want]


def compute_from_csv(path: Path, scenario=None, chunk_rows: int = 20000) -> dict:
    """Metrics of a results CSV, streamed: memory stays flat however long the run.

    Reads only the needed columns, chunk by chunk, and accumulates the same sums as
    :func:`compute` (sums of squares, absolute differences, maxima)."""
    spec = getattr(scenario, "metrics", None)
    s = settings(spec)
    with open(path) as fh:
        header = fh.readline().strip().split(",")
        cols = needed_columns(header, spec)
        idx = [header.index(c) for c in cols]
        col = {c: i for i, c in enumerate(cols)}
        acc = _Accumulator(cols, s)
        while True:
            lines = [ln for _, ln in zip(range(chunk_rows), fh)]
            if not lines:
                break
            block = np.loadtxt(lines, delimiter=",", usecols=idx, ndmin=2, dtype=float)
            acc.add(block, col)
    return acc.result(col)


class _Accumulator:
    """Streaming version of compute(): identical definitions, summed chunk by chunk."""

    def __init__(self, cols, s):
        self.s = s
        self.n = 0
        self.sums: dict = {}
        self.last = None
        self.first_row = None

    def _add(self, key, value):
        self.sums[key] = self.sums.get(key, 0.0) + value

    def add(self, block, col):
        s = self.s
        P, T, F, C = s["plant"], s["trajectory"], s["filter"], s["controller"]
        t = block[:, col["time"]]
        after = t >= s["transient"] - 1e-12
        self.n += len(t)
        self._add("n_after", int(np.sum(after)))
        for state, ref in TRACKED.items():
            a, b = f"{P}.{state}", f"{T}.{ref}"
            if a in col and b in col:
                e = block[:, col[a]] - block[:, col[b]]
                self._add(("tr", state), float(np.sum(e * e)))
                self._add(("tra", state), float(np.sum(e[after] ** 2)))
        pos = [(f"{P}.{k}", f"{T}.{r}") for k, r in (("x", "x_d"), ("y", "y_d"), ("z", "z_d"))]
        if all(a in col and b in col for a, b in pos):
            d2 = sum((block[:, col[a]] - block[:, col[b]]) ** 2 for a, b in pos)
            self._add("pos", float(np.sum(d2)))
        for state in STATES:
            a, b = f"{F}.{state}", f"{P}.{state}"
            if a in col and b in col:
                e = block[:, col[a]] - block[:, col[b]]
                self._add(("est", state), float(np.sum(e * e)))
        for u in CONTROLS:
            c = f"{C}.{u}"
            if c in col:
                x = block[:, col[c]]
                prev = self.last[col[c]] if self.last is not None else x[0]
                self._add(("tv", u), float(abs(x[0] - prev) + np.sum(np.abs(np.diff(x)))))
                self.sums[("pk", u)] = max(self.sums.get(("pk", u), 0.0), float(np.max(np.abs(x))))
        for ang in ("phi", "theta"):
            c = f"{P}.{ang}"
            if c in col:
                self.sums[("pk", ang)] = max(self.sums.get(("pk", ang), 0.0),
                                             float(np.max(np.abs(block[:, col[c]]))))
        self.last = block[-1].copy()

    def result(self, col):
        s = self.s
        out: dict = {"transient_s": s["transient"]}
        n, na = self.n, self.sums.get("n_after", 0)
        root = lambda key, m: float(np.sqrt(self.sums[key] / m)) if m else None  # noqa: E731
        P, T = s["plant"], s["trajectory"]
        tr = {k: root(("tr", k), n) for k in TRACKED if ("tr", k) in self.sums}
        if tr:
            out["tracking_rmse"] = tr
            out["tracking_rmse_after_transient"] = {k: root(("tra", k), na) for k in tr}
            out["tracking_final_error"] = {k: float(abs(self.last[col[f"{P}.{k}"]] - self.last[col[f"{T}.{r}"]]))
                                           for k, r in TRACKED.items() if k in tr}
            if "pos" in self.sums:
                out["tracking_position_error_final_m"] = float(np.sqrt(sum(
                    (self.last[col[f"{P}.{k}"]] - self.last[col[f"{T}.{r}"]]) ** 2
                    for k, r in (("x", "x_d"), ("y", "y_d"), ("z", "z_d")))))
                out["tracking_position_rmse_m"] = root("pos", n)
        est = {k: root(("est", k), n) for k in STATES if ("est", k) in self.sums}
        if est:
            out["estimation_rmse"] = est
        tv = {u: self.sums[("tv", u)] for u in CONTROLS if ("tv", u) in self.sums}
        if tv:
            out["control_total_variation"] = tv
        peaks = {k: self.sums[("pk", k)] for k in (*CONTROLS, "phi", "theta") if ("pk", k) in self.sums}
        if peaks:
            out["peaks"] = peaks
        return out
