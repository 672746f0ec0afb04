"""Score and constraints of one candidate from its runs on the K tuning seeds.

Per seed, an objective is the weighted sum of its metrics. Over the seeds it is scored by the
robust statistic mean + c * std (sample standard deviation, c = ``robust_c``; rule of our own:
it prefers gains that are good on every noise realisation, not on average only). A candidate
is feasible when every seed's run finished (no divergence: the scenario's bounds stop a run
that leaves them), its peak tilt is within ``max_tilt_rad`` (Remark 6), its saturation share
within ``max_saturated_share`` and every ``upper`` limit holds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

from .spec import Spec


@dataclass
class Outcome:
    scores: list[Optional[float]]        # one per objective (None when not computable)
    feasible: bool
    reason: str                          # why infeasible ("" when feasible)
    per_seed: dict = field(default_factory=dict)   # seed -> {"status", "error", metric: value}

    def told(self, spec: Spec) -> list[float]:
        """Values told to the optimiser: the scores, or failure_score when infeasible."""
        if not self.feasible:
            return [spec.failure_score] * len(self.scores)
        return [float(s) for s in self.scores]


def robust(xs: list[float], c: float) -> float:
    mean = sum(xs) / len(xs)
    if len(xs) < 2:
        return mean
    std = math.sqrt(sum((x - mean) ** 2 for x in xs) / (len(xs) - 1))
    return mean + c * std


def outcome(spec: Spec, runs: dict) -> Outcome:
    """runs: seed -> result of adapter.evaluate."""
    per_seed, reasons = {}, []
    for seed, res in runs.items():
        row = {"status": res["status"], "error": res.get("error", "")}
        for m in spec.metrics:
            row[m] = res.get("metrics", {}).get(m)
        per_seed[seed] = row
        if res["status"] != "ok":
            reasons.append(f"seed {seed}: run failed ({res.get('error', '')[:120]})")
            continue
        tilt = row.get("peak_tilt_rad")
        if tilt is not None and tilt > spec.max_tilt_rad:
            reasons.append(f"seed {seed}: peak tilt {tilt:.3g} rad > {spec.max_tilt_rad:.3g}")
        share = row.get("saturated_share")
        if share is not None and share > spec.max_saturated_share:
            reasons.append(f"seed {seed}: saturated share {share:.3g} > {spec.max_saturated_share:.3g}")
        for m, lim in spec.upper.items():
            v = row.get(m)
            if v is None or v > lim:
                reasons.append(f"seed {seed}: {m} {v} > {lim}")
    scores = []
    for obj in spec.objectives:
        vals = []
        for seed in spec.seeds:
            row = per_seed.get(seed, {})
            terms = [row.get(m) for m in obj.terms]
            if row.get("status") == "ok" and all(isinstance(t, float) and math.isfinite(t) for t in terms):
                vals.append(sum(w * t for w, t in zip(obj.terms.values(), terms)))
        if len(vals) == len(spec.seeds):
            scores.append(robust(vals, spec.robust_c))
        else:
            scores.append(None)
            if not reasons:
                reasons.append(f"{obj.name}: a metric is missing in a run")
    return Outcome(scores, not reasons, "; ".join(reasons), per_seed)
