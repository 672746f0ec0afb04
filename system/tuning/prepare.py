"""What a study runs, made from its spec before the first candidate (rules of our own):

* ``screen_inert``: each tuned parameter is run at its low and at its high bound, every other at the
  baseline (the base scenario's values, Table 2 for the default spec), on the first tuning seed;
  a parameter for which no metric the score or the constraints read changes at all (bit for bit)
  at either bound is inert there and left out of the search (held at its baseline value). Example:
  A1-A4 of the conventional law, which replaces every shunting state by the clipped error
  (docs/controller.md 2.5), so the decay rates A never enter it. The excluded names are kept in
  the study (``inert``) and written into validation.md and comparison.md.
* ``objective.normalise``: each term of the objective is divided by this law's own baseline value
  (the mean over the tuning seeds), so every term is 1 at the baseline whatever its unit or size:
  the score no longer depends on which law a shared weight was balanced for.

Both are deterministic (fixed seeds), so a resumed study makes the same prepared spec (its
fingerprint checks it).
"""
from __future__ import annotations

import copy
import math

from .spec import Objective, Spec, TuneError
from .study import run_tasks


def _task(spec: Spec, values: dict, seed: int) -> dict:
    return {"scenario": str(spec.scenario), "overrides": spec.overrides(values, seed), "native": spec.native}


def screen(spec: Spec, pool) -> list[str]:
    """The tuned parameters that change none of the spec's metrics at their bounds (first seed)."""
    seed = spec.seeds[0]
    names = list(spec.space)
    tasks = [_task(spec, {}, seed)]
    for n in names:
        tasks += [_task(spec, {n: spec.space[n].low}, seed), _task(spec, {n: spec.space[n].high}, seed)]
    res = run_tasks(pool, tasks, f"screen-{spec.law}")
    if res[0]["status"] != "ok":
        raise TuneError(f"{spec.path}: screen_inert: the baseline run failed on seed {seed}: {res[0]['error'][:200]}")
    base = {m: res[0]["metrics"].get(m) for m in spec.metrics}
    inert = []
    for i, n in enumerate(names):
        runs = res[1 + 2 * i: 3 + 2 * i]
        if all(r["status"] == "ok" and {m: r["metrics"].get(m) for m in spec.metrics} == base for r in runs):
            inert.append(n)
    return inert


def normalisers(spec: Spec, pool) -> dict:
    """{metric: the baseline's mean over the tuning seeds} of every objective term."""
    res = run_tasks(pool, [_task(spec, {}, s) for s in spec.seeds], f"norm-{spec.law}")
    out = {}
    for m in {m for o in spec.objectives for m in o.terms}:
        vals = [r["metrics"].get(m) for r in res if r["status"] == "ok"]
        if len(vals) != len(spec.seeds) or not all(isinstance(v, float) and math.isfinite(v) and v > 0 for v in vals):
            raise TuneError(f"{spec.path}: objective.normalise: the baseline gives no positive {m} on every "
                            f"tuning seed ({vals})")
        out[m] = sum(vals) / len(vals)
    return out


def prepare(spec: Spec, pool) -> Spec:
    """The spec the study runs: inert parameters left out, objective terms normalised."""
    sp = copy.deepcopy(spec)
    if sp.screen_inert:
        sp.inert = screen(sp, pool)
        if len(sp.inert) == len(sp.space):
            raise TuneError(f"{sp.path}: screen_inert: no tuned parameter has an effect ({', '.join(sp.inert)})")
        for n in sp.inert:
            del sp.space[n]
            sp.baseline.pop(n, None)
        sp.enqueue = [{k: v for k, v in e.items() if k not in sp.inert} for e in sp.enqueue]
    if sp.normalise:
        sp.normalisers = normalisers(sp, pool)
        sp.objectives = [Objective(o.name, {m: w / sp.normalisers[m] for m, w in o.terms.items()})
                         for o in sp.objectives]
    return sp


def describe(spec: Spec) -> list[str]:
    """Markdown lines: what prepare changed (for validation.md and comparison.md)."""
    lines = []
    if spec.screen_inert:
        lines.append(f"- {spec.law}: inert parameters left out of the search: "
                     + (", ".join(spec.inert) if spec.inert else "none")
                     + f" (no effect on the objective or the constraints at the baseline, each at its bounds, "
                       f"seed {spec.seeds[0]}); {len(spec.space)} parameters tuned.")
    if spec.normalise:
        lines.append(f"- {spec.law}: objective normalised by this law's baseline (mean over seeds {spec.seeds}): "
                     + ", ".join(f"{m} / {v:.4g}" for m, v in spec.normalisers.items()) + ".")
    return lines
