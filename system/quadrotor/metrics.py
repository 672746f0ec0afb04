"""Metrics of a quadrotor run, accumulated while the rows stream (no re-read of results.csv).

Column names are ``component.variable``. Component names default to those of
``system/quadrotor/quadrotor.ssd`` and can be changed in a scenario's ``[metrics]`` table:

    application = "quadrotor"
    [metrics]
    transient = 10.0        # s; the "after transient" figures start here
    plant = "plant"
    trajectory = "trajectory"
    filter = "filter"
    controller = "controller"

* ``tracking_rmse`` {x, y, z, psi}: true state against reference, whole run;
  ``tracking_rmse_after_transient`` from ``transient`` on; ``tracking_final_error``;
  ``tracking_position_rmse_m``, ``tracking_position_error_final_m`` (3D distance),
  ``tracking_position_rmse_after_transient_m`` (the 3D error from ``transient`` on: the figure a
  run leads with, since the whole-run RMSE is mostly the start-up transient).
* ``estimation_rmse`` {12 states}: filter estimate against true state, whole run
  (present when a filter is in the loop).
* ``control_total_variation`` {thrust, tau_roll, tau_pitch, tau_yaw}: sum of absolute
  step-to-step changes (the chattering measure of the paper's Fig 5).
* ``peaks``: max |input| and max |phi|, |theta| (Remarks 6 and 7).
* ``saturated_share``: share of rows with ``controller.saturated`` set (> 0.5), when that output
  is recorded (tuning records it).

Rows are buffered (only the needed columns) and summed in numpy blocks of ``CHUNK_ROWS``:
memory stays flat however long the run.
"""
from __future__ import annotations

import math
from operator import itemgetter

import numpy as np

from quadrotor_cosim.components.common.interface import CONTROL_NAMES, STATE_NAMES, TRACKED
from quadrotor_cosim.system.engine.errors import ConfigurationError

POSITION = (("x", "x_d"), ("y", "y_d"), ("z", "z_d"))
ROLES = ("plant", "trajectory", "filter", "controller")   # component names, set in [metrics]
DEFAULTS = {"transient": 10.0, **{r: r for r in ROLES}}
CHUNK_ROWS = 20000


def settings(spec: dict | None, where: str = "scenario") -> dict:
    """The [metrics] table checked, defaults filled in."""
    spec = dict(spec or {})
    bad = sorted(set(spec) - set(DEFAULTS))
    if bad:
        raise ConfigurationError(f"{where}: [metrics]: unknown keys {bad}; valid: {sorted(DEFAULTS)}")
    t = spec.get("transient", DEFAULTS["transient"])
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0:
        raise ConfigurationError(f"{where}: [metrics]: transient must be a number of seconds >= 0, got {t!r}")
    for r in ROLES:
        if r in spec and not isinstance(spec[r], str):
            raise ConfigurationError(f"{where}: [metrics]: {r} must be a component name, got {spec[r]!r}")
    return {**DEFAULTS, **spec, "transient": float(t)}


def needed_columns(columns: list[str], s: dict) -> list[str]:
    """The columns the metrics read (a long run records many more)."""
    P, T, F, C = s["plant"], s["trajectory"], s["filter"], s["controller"]
    want = {"time"} | {f"{P}.{k}" for k in STATE_NAMES} | {f"{T}.{r}" for r in TRACKED.values()} \
        | {f"{F}.{k}" for k in STATE_NAMES} | {f"{C}.{u}" for u in CONTROL_NAMES} | {f"{C}.saturated"}
    return [c for c in columns if c in want]


class StreamingMetrics:
    """Receives every row; sums of squares, absolute differences and maxima per block."""

    def __init__(self, s: dict, columns: list[str]):
        self.s = s
        cols = needed_columns(columns, s)
        self.col = {c: i for i, c in enumerate(cols)}
        idx = [columns.index(c) for c in cols]
        self.pick = itemgetter(*idx) if len(idx) > 1 else (lambda row, i=idx[0]: (row[i],))
        self.idx = idx
        self.width = len(columns)
        self.buffer: list[tuple] = []
        self.pieces: list[np.ndarray] = []   # rows that came in blocks (the engine's C loop)
        self.piece_rows = 0
        self.n = 0
        self.sums: dict = {}
        self.last = None

    def __call__(self, row) -> None:
        self.buffer.append(self.pick(row))
        if len(self.buffer) >= CHUNK_ROWS:
            self.flush()

    def block(self, data: bytes, columns: int = 0) -> None:
        """Rows as the bytes of rows x columns doubles; summed in the same CHUNK_ROWS blocks as
        rows one by one, so the sums are the same to the last bit."""
        if self.buffer:
            self._piece(np.array(self.buffer, dtype=float))
            self.buffer.clear()
        self._piece(np.frombuffer(data, dtype=float).reshape(-1, self.width)[:, self.idx])
        while self.piece_rows >= CHUNK_ROWS:
            rows = np.concatenate(self.pieces)
            self.pieces = [rows[CHUNK_ROWS:]] if len(rows) > CHUNK_ROWS else []
            self.piece_rows = len(rows) - CHUNK_ROWS
            self.add(rows[:CHUNK_ROWS])

    def _piece(self, rows: np.ndarray) -> None:
        self.pieces.append(rows)
        self.piece_rows += len(rows)

    def flush(self) -> None:
        if self.buffer:
            self._piece(np.array(self.buffer, dtype=float))
            self.buffer.clear()
        if self.pieces:
            rows = np.concatenate(self.pieces)
            self.pieces, self.piece_rows = [], 0
            self.add(rows)

    def _add(self, key, value):
        self.sums[key] = self.sums.get(key, 0.0) + value

    def add(self, block: np.ndarray) -> None:
        s, col = self.s, self.col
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
        pos = [(f"{P}.{k}", f"{T}.{r}") for k, r in POSITION]
        if all(a in col and b in col for a, b in pos):
            d2 = sum((block[:, col[a]] - block[:, col[b]]) ** 2 for a, b in pos)
            self._add("pos", float(np.sum(d2)))
        for state in STATE_NAMES:
            a, b = f"{F}.{state}", f"{P}.{state}"
            if a in col and b in col:
                e = block[:, col[a]] - block[:, col[b]]
                self._add(("est", state), float(np.sum(e * e)))
        for u in CONTROL_NAMES:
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
        sat = f"{C}.saturated"
        if sat in col:
            self._add("sat", int(np.sum(block[:, col[sat]] > 0.5)))
        self.last = block[-1].copy()

    def result(self) -> dict:
        self.flush()
        s, col = self.s, self.col
        out: dict = {"transient_s": s["transient"]}
        if self.last is None:
            return out
        n, na = self.n, self.sums.get("n_after", 0)
        P, T = s["plant"], s["trajectory"]

        def root(key, m):
            return float(np.sqrt(self.sums[key] / m)) if m else None   # None: no sample

        def err(k, r):
            return self.last[col[f"{P}.{k}"]] - self.last[col[f"{T}.{r}"]]
        tr = {k: root(("tr", k), n) for k in TRACKED if ("tr", k) in self.sums}
        if tr:
            out["tracking_rmse"] = tr
            out["tracking_rmse_after_transient"] = {k: root(("tra", k), na) for k in tr}
            out["tracking_final_error"] = {k: float(abs(err(k, r))) for k, r in TRACKED.items() if k in tr}
            if "pos" in self.sums:
                out["tracking_position_error_final_m"] = float(np.sqrt(sum(err(k, r) ** 2 for k, r in POSITION)))
                out["tracking_position_rmse_m"] = root("pos", n)
                after = [out["tracking_rmse_after_transient"].get(k) for k, _ in POSITION]
                if all(isinstance(x, float) for x in after):   # the RMSE of the 3-D error after the transient
                    out["tracking_position_rmse_after_transient_m"] = math.sqrt(sum(x * x for x in after))
        est = {k: root(("est", k), n) for k in STATE_NAMES if ("est", k) in self.sums}
        if est:
            out["estimation_rmse"] = est
        tv = {u: self.sums[("tv", u)] for u in CONTROL_NAMES if ("tv", u) in self.sums}
        if tv:
            out["control_total_variation"] = tv
        peaks = {k: self.sums[("pk", k)] for k in (*CONTROL_NAMES, "phi", "theta") if ("pk", k) in self.sums}
        if peaks:
            out["peaks"] = peaks
        if "sat" in self.sums and n:
            out["saturated_share"] = self.sums["sat"] / n
        return out
