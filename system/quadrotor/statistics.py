"""Verdicts over many noise seeds: paired differences, Student t confidence intervals, the rule.

Every claim of the report compares two sides (two controllers, two filters, or ours against the
paper's printed number) run with the same seeds 1..n, so each pair of runs sees the same noise
sequence (the ``seed`` of the scenario drives the disturbance generator). For a claim the
quantity is the per-seed paired difference d_k = a_k - b_k; its mean and the 95 % confidence
interval of that mean from Student's t with n - 1 degrees of freedom:

    mean(d) +/- t_{0.975, n-1} * s_d / sqrt(n)

(s_d the sample standard deviation of the d_k). ``VERDICT_RULE`` states how an interval becomes
a verdict; it is printed in the report. The runs go through the ensemble driver
(system/engine/ensemble.py: this process, a LocalCluster of worker processes or an existing
Dask scheduler).
"""
from __future__ import annotations

import math
import re
import sys
from pathlib import Path
from typing import Optional

CONFIDENCE = 0.95
# our own rules (not from the paper or the literature), stated once and printed in the report
MAGNITUDE_TOLERANCE = 0.10   # relative: a magnitude matches the paper's printed number within 10 %
EQUAL_TOLERANCE = 0.01       # relative: "the same estimates" means within 1 % of the reference side
SINGLE_SEED = "single seed, no CI"
REPRODUCED, NOT_REPRODUCED, INCONCLUSIVE = "reproduced", "not reproduced", "inconclusive"

VERDICT_RULE = (
    "Each claim compares two sides run with the same seeds (paired: both controllers or both "
    "filters see the same noise). For each quantity the per-seed difference d = a - b gives the "
    "mean difference and its 95 % confidence interval (Student t, n - 1 degrees of freedom, "
    "on the paired differences). Direction claims: **reproduced** where the interval lies "
    "entirely on the side the paper claims, **not reproduced** where it lies entirely on the "
    "other side, **inconclusive** where it contains 0. Magnitude claims (ours against the "
    f"paper's printed number): reproduced where the interval of our mean lies within "
    f"±{100 * MAGNITUDE_TOLERANCE:.0f} % of the paper's number, not reproduced where it lies "
    "entirely outside that band, inconclusive where it straddles its edge. Equality claims "
    f"(\"the same estimates\"): reproduced where the interval lies within ±{100 * EQUAL_TOLERANCE:.0f} % "
    "of the reference side's mean, not reproduced where it lies entirely outside. A claim over "
    "several quantities is reproduced when every quantity is, not reproduced when any is, "
    "inconclusive otherwise. The 10 % and 1 % bands are our own choice, not the paper's. With one "
    f"seed there is no interval: the verdict reads \"{SINGLE_SEED}\" and gives the direction only.")


# ----------------------------------------------------------------------------- the numbers
def t_quantile(n: int, confidence: float = CONFIDENCE) -> float:
    """Two-sided Student t quantile t_{(1 + confidence)/2, n - 1}."""
    from scipy.stats import t
    return float(t.ppf(0.5 + confidence / 2.0, n - 1))


def mean_ci(xs: list[float], confidence: float = CONFIDENCE) -> dict:
    """Mean of xs and its Student t interval (None with fewer than two finite values)."""
    xs = [float(x) for x in xs]
    n = len(xs)
    if n == 0 or not all(math.isfinite(x) for x in xs):
        return {"n": n, "mean": math.nan, "half_width": None, "ci95": None}
    mean = math.fsum(xs) / n
    if n < 2:
        return {"n": n, "mean": mean, "half_width": None, "ci95": None}
    sd = math.sqrt(math.fsum((x - mean) ** 2 for x in xs) / (n - 1))
    half = t_quantile(n, confidence) * sd / math.sqrt(n)
    return {"n": n, "mean": mean, "half_width": half, "ci95": [mean - half, mean + half]}


def paired(a: list[float], b: list[float]) -> dict:
    """Paired comparison of two sides over the same seeds: each side's mean and the mean paired
    difference a - b with its interval."""
    if len(a) != len(b):
        raise ValueError(f"paired samples of different length ({len(a)} and {len(b)})")
    diffs = [x - y for x, y in zip(a, b)]
    d = mean_ci(diffs)
    return {"n_seeds": len(diffs), "mean_a": mean_ci(a)["mean"], "mean_b": mean_ci(b)["mean"],
            "mean_difference": d["mean"], "half_width": d["half_width"], "ci95": d["ci95"],
            "differences": diffs}


# ----------------------------------------------------------------------------- the rule
def direction_verdict(stat: dict, claimed: str) -> str:
    """claimed: 'negative' (the paper says a < b) or 'positive' (a > b)."""
    if claimed not in ("negative", "positive"):
        raise ValueError(f"claimed side must be 'negative' or 'positive', not {claimed!r}")
    m = stat["mean_difference"]
    if not math.isfinite(m):
        return NOT_REPRODUCED            # a side diverged: no number to compare
    ci = stat["ci95"]
    if ci is None:
        side = "negative" if m < 0 else "positive" if m > 0 else "zero"
        return f"{SINGLE_SEED} ({'on' if side == claimed else 'not on'} the claimed side)"
    lo, hi = ci
    on_claimed = hi < 0 if claimed == "negative" else lo > 0
    on_other = lo > 0 if claimed == "negative" else hi < 0
    return REPRODUCED if on_claimed else NOT_REPRODUCED if on_other else INCONCLUSIVE


def band_verdict(stat: dict, reference: float, tolerance: float) -> str:
    """The interval of ``mean_difference`` (ours - reference, or a - b) against the band
    ±tolerance * |reference|."""
    m = stat["mean_difference"]
    band = tolerance * abs(reference)
    if not math.isfinite(m):
        return NOT_REPRODUCED
    ci = stat["ci95"]
    if ci is None:
        return f"{SINGLE_SEED} ({'inside' if abs(m) <= band else 'outside'} ±{100 * tolerance:.0f} %)"
    lo, hi = ci
    if -band <= lo and hi <= band:
        return REPRODUCED
    if hi < -band or lo > band:
        return NOT_REPRODUCED
    return INCONCLUSIVE


def combine(verdicts: list[str]) -> str:
    """Several quantities of one claim: reproduced when all are, not reproduced when any is."""
    if any(v.startswith(SINGLE_SEED) for v in verdicts):
        return SINGLE_SEED
    if verdicts and all(v == REPRODUCED for v in verdicts):
        return REPRODUCED
    if any(v == NOT_REPRODUCED for v in verdicts):
        return NOT_REPRODUCED
    return INCONCLUSIVE


# ----------------------------------------------------------------------------- running the seeds
def _outcome(info: dict) -> dict:
    """completed (1/0), and for a failed run its first error line and the time it stopped at."""
    if info.get("complete", False):
        return {"completed": 1.0}
    failure = str(info.get("error", "")).splitlines()[0] if info.get("error") else "incomplete"
    at = re.search(r"at t = ([0-9.eE+-]+) s", failure)
    return {"completed": 0.0, "failure": failure, "failed_at_s": float(at.group(1)) if at else math.nan}


RUNS_FILE = "metrics.json"     # every run's flat metrics, under DIR/runs/
TRACES_FILE = "traces.npz"     # the rows of the runs the figures draw, under DIR/runs/


def _flat(res: dict) -> dict:
    info = dict(res.get("info") or {})
    info.setdefault("complete", res.get("status") == "ok")
    if res.get("error") and not info.get("error"):
        info["error"] = res["error"]
    out = dict(res.get("metrics") or {})
    out.update(_outcome(info))
    return out


def run_seeds(scenario_files: dict, seeds: list[int], out: Path, stop_time: Optional[float] = None,
              workers: int = 2, scheduler: Optional[str] = None, serial: bool = False,
              progress: bool = True, traces=(), native: Optional[bool] = None) -> dict:
    """Run every scenario once per seed on the ensemble driver (system/engine/ensemble.py: the
    FMUs of each scenario instantiated once per worker and reset between seeds; native builds
    where they can be made, bit-identical to the Python FMUs). Returns {scenario name: {seed:
    flat metrics}} (flat as in sweep.csv: 'estimation_rmse.vx', ...; a run that diverged keeps
    its metrics up to the failure with ``completed = 0``; a run that could not run maps to None,
    its error under '_errors'), and under '_traces' {(name, seed): api.Results} of the runs in
    ``traces``. Writes DIR/runs/metrics.json and DIR/runs/traces.npz (load_runs reads them)."""
    import json

    from quadrotor_cosim.system.api import LOADER, Results, native_available
    from quadrotor_cosim.system.engine.ensemble import Pool, RunSpec
    native = native_available() if native is None else native
    wanted = set(traces)
    specs = [RunSpec(run_id=f"{name}/seed_{seed}", scenario=str(path), structure={"native": 2 if native else False},
                     seed=seed, stop_time=stop_time, keep="traces" if (name, seed) in wanted else "metrics",
                     tag=(name, seed))
             for name, path in scenario_files.items() for seed in seeds]
    results: dict = {name: {} for name in scenario_files}
    errors: dict = {}
    kept: dict = {}
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(specs), unit="run", desc="report", file=sys.stderr, mininterval=0.5)

    def finish(res):
        name, seed = res["tag"]
        if res.get("info") or res.get("status") == "ok":
            results[name][seed] = _flat(res)
        else:
            results[name][seed] = None
        if res.get("status") != "ok" and not res.get("info"):
            errors[res["run_id"]] = res.get("error", "")
        if res.get("trace") is not None:
            tr = res["trace"]
            kept[(name, seed)] = Results(tr["columns"], tr["units"], tr["data"], res["info"])
        if bar is not None:
            bar.update(1)

    try:
        with Pool(1 if serial else workers, None if serial else scheduler) as pool:
            finished = pool.run(specs, LOADER, finish)
            where = pool.describe()
    finally:
        if bar is not None:
            bar.close()
    runs = Path(out) / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    (runs / RUNS_FILE).write_text(json.dumps({"seeds": seeds, "runs": {f"{n}/seed_{s}": m for n, d in results.items()
                                                                       for s, m in d.items()},
                                              "errors": errors}, indent=1, sort_keys=True) + "\n")
    _save_traces(runs / TRACES_FILE, kept)
    if not finished:
        raise KeyboardInterrupt("the report's runs were stopped")
    results["_errors"] = errors
    results["_traces"] = kept
    results["_where"] = f"{'native FMI 2.0 builds' if native else 'Python FMUs'} in {where}"
    return results


def _save_traces(path: Path, kept: dict) -> None:
    import json

    import numpy as np
    arrays = {f"t{i}": r.data for i, r in enumerate(kept.values())}
    index = [{"name": n, "seed": s, "columns": r.columns, "units": r.units} for (n, s), r in kept.items()]
    np.savez_compressed(path, index=np.array(json.dumps(index)), **arrays)


def load_runs(scenario_files: dict, seeds: list[int], out: Path) -> dict:
    """The output of run_seeds rebuilt from DIR/runs/ (metrics.json, traces.npz): the report's
    text, tables and figures again without running."""
    import json

    import numpy as np
    from quadrotor_cosim.system.api import Results
    runs = Path(out) / "runs"
    saved = json.loads((runs / RUNS_FILE).read_text())
    results: dict = {name: {} for name in scenario_files}
    errors = dict(saved.get("errors", {}))
    for name in scenario_files:
        for seed in seeds:
            m = saved["runs"].get(f"{name}/seed_{seed}")
            results[name][seed] = m
            if m is None:
                errors.setdefault(f"{name}/seed_{seed}", "no metrics in the saved runs")
    kept = {}
    if (runs / TRACES_FILE).is_file():
        with np.load(runs / TRACES_FILE) as z:
            for i, e in enumerate(json.loads(str(z["index"]))):
                kept[(e["name"], e["seed"])] = Results(e["columns"], e["units"], z[f"t{i}"], {})
    results["_errors"] = errors
    results["_traces"] = kept
    return results
