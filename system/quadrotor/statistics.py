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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

CONFIDENCE = 0.95
SINGLE_SEED = "single seed, no CI"
REPRODUCED, PARTLY, NOT_REPRODUCED, INCONCLUSIVE = ("reproduced", "partly reproduced", "not reproduced",
                                                    "inconclusive")
EQUAL = "equal within the margin"   # a quantity of a direction claim: neither side better by the margin
VERDICTS = (REPRODUCED, PARTLY, NOT_REPRODUCED, INCONCLUSIVE)

VERDICT_RULE = (
    "Each claim compares two sides run with the same seeds (paired: both controllers or both "
    "filters see the same noise). For each quantity the per-seed difference d = a - b gives the "
    "mean difference and its 95 % confidence interval (Student t, n - 1 degrees of freedom, "
    "on the paired differences). Every claim states a **practical-equivalence margin** m (in the "
    "table 'Margins' below, each with its reason): a difference whose interval lies inside ±m is "
    "practically zero. Direction claims (\"a is lower than b\"): **reproduced** where the interval "
    "lies entirely beyond -m on the side the paper claims (better by more than the margin), "
    "**not reproduced** where it lies entirely beyond +m on the other side, **equal within the "
    "margin** where it lies inside ±m (not reproduced: no practical difference), **inconclusive** "
    "where it straddles -m or +m. Magnitude claims (ours against the paper's printed number) and "
    "equality claims (\"the same estimates\"): reproduced where the interval of the difference "
    "lies inside ±m, not reproduced where it lies entirely outside, inconclusive where it "
    "straddles an edge. A claim over several quantities is **reproduced** when every quantity is, "
    "**partly reproduced** when some are (the breakdown says which), not reproduced when none is "
    "and at least one is not reproduced or equal, inconclusive otherwise. Where the paper words a "
    "claim without naming quantities (\"more accurate state estimates\") the claim is tested on "
    "the one aggregate named with it, and the per-state table beside it is shown, not voted. The "
    "margins are our own choices, not the paper's. With one seed there is no interval: the "
    f"verdict reads \"{SINGLE_SEED}\" and gives the direction only.")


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
def direction_verdict(stat: dict, claimed: str, margin: float = 0.0) -> str:
    """claimed: 'negative' (the paper says a < b) or 'positive' (a > b); ``margin`` >= 0 in the
    quantity's unit (see VERDICT_RULE)."""
    if claimed not in ("negative", "positive"):
        raise ValueError(f"claimed side must be 'negative' or 'positive', not {claimed!r}")
    if not margin >= 0:
        raise ValueError(f"margin must be >= 0, got {margin!r}")
    m = stat["mean_difference"]
    if not math.isfinite(m):
        return NOT_REPRODUCED            # a side diverged: no number to compare
    sign = -1.0 if claimed == "negative" else 1.0
    ci = stat["ci95"]
    if ci is None:
        gain = sign * m
        where = "beyond the margin on" if gain > margin else "inside the margin of" if gain >= -margin else "beyond the margin against"
        return f"{SINGLE_SEED} ({where} the claimed side)"
    lo, hi = sorted((sign * ci[0], sign * ci[1]))   # the claimed side is now the positive one
    if lo > margin:
        return REPRODUCED
    if hi < -margin:
        return NOT_REPRODUCED
    if -margin <= lo and hi <= margin:
        return EQUAL
    return INCONCLUSIVE


def band_verdict(stat: dict, margin: float) -> str:
    """The interval of ``mean_difference`` (ours - reference, or a - b) against the band ±margin
    (magnitude and equality claims)."""
    m = stat["mean_difference"]
    if not math.isfinite(m):
        return NOT_REPRODUCED
    ci = stat["ci95"]
    if ci is None:
        return f"{SINGLE_SEED} ({'inside' if abs(m) <= margin else 'outside'} the margin)"
    lo, hi = ci
    if -margin <= lo and hi <= margin:
        return REPRODUCED
    if hi < -margin or lo > margin:
        return NOT_REPRODUCED
    return INCONCLUSIVE


def combine(verdicts: list[str]) -> str:
    """Several quantities of one claim: reproduced when all are, partly when some are, not
    reproduced when none is and one is not reproduced (or equal on a direction claim)."""
    if any(v.startswith(SINGLE_SEED) for v in verdicts):
        return SINGLE_SEED
    n_ok = sum(v == REPRODUCED for v in verdicts)
    if verdicts and n_ok == len(verdicts):
        return REPRODUCED
    if n_ok:
        return PARTLY
    if any(v in (NOT_REPRODUCED, EQUAL) for v in verdicts):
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
# every finished run's flat metrics, one JSON line each, appended as it finishes (crash-only: a
# stopped or killed report keeps them, and writes nothing after the stop); removed once RUNS_FILE is written
PARTIAL_FILE = "metrics.partial.jsonl"


def _flat(res: dict) -> dict:
    info = dict(res.get("info") or {})
    info.setdefault("complete", res.get("status") == "ok")
    if res.get("error") and not info.get("error"):
        info["error"] = res["error"]
    out = dict(res.get("metrics") or {})
    out.update(_outcome(info))
    return out


@dataclass(frozen=True)
class Job:
    """One scenario file run once per seed, with parameter overrides ({component: {name: value}})."""
    scenario: Path
    seeds: tuple
    parameters: dict = field(default_factory=dict, hash=False)


def jobs_of(scenario_files: dict, seeds) -> dict:
    """{name: Job} of scenario files run unchanged on the same seeds."""
    return {name: Job(Path(path), tuple(seeds)) for name, path in scenario_files.items()}


def run_seeds(jobs: dict, out: Path, stop_time: Optional[float] = None,
              workers: int = 2, scheduler: Optional[str] = None, serial: bool = False,
              progress: bool = True, traces=(), native: Optional[bool] = None,
              trace_columns=None) -> dict:
    """Run every job once per seed on the ensemble driver (system/engine/ensemble.py: the FMUs
    of each scenario instantiated once per worker and reset between runs, whatever their
    parameters; native builds where they can be made, bit-identical to the Python FMUs).
    Returns {job name: {seed: flat metrics}} (flat as in sweep.csv: 'estimation_rmse.vx', ...;
    a run that diverged keeps its metrics up to the failure with ``completed = 0``; a run that
    could not run maps to None, its error under '_errors'), and under '_traces' {(name, seed):
    api.Results} of the runs in ``traces`` (only the columns ``trace_columns`` accepts, when
    given). Writes DIR/runs/metrics.json and DIR/runs/traces.npz (load_runs reads them)."""
    import json

    from quadrotor_cosim.system.api import LOADER, native_available
    from quadrotor_cosim.system.engine.ensemble import Pool, RunSpec
    native = native_available() if native is None else native
    wanted = set(traces)
    specs = [RunSpec(run_id=f"{name}/seed_{seed}", scenario=str(job.scenario),
                     structure={"native": 2 if native else False}, parameters=job.parameters,
                     seed=seed, stop_time=stop_time, keep="traces" if (name, seed) in wanted else "metrics",
                     tag=(name, seed))
             for name, job in jobs.items() for seed in job.seeds]
    results: dict = {name: {} for name in jobs}
    errors: dict = {}
    kept: dict = {}
    bar = None
    pool = Pool(1 if serial else workers, None if serial else scheduler)   # reached before anything is written
    try:
        runs = Path(out) / "runs"
        runs.mkdir(parents=True, exist_ok=True)
        partial = open(runs / PARTIAL_FILE, "w")
    except BaseException:
        pool.close()
        raise
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(specs), unit="run", desc="report", file=sys.stderr, mininterval=0.5)

    def finish(res):
        name, seed = res["tag"]
        results[name][seed] = _flat(res) if res.get("info") or res.get("status") == "ok" else None
        if res.get("status") != "ok" and not res.get("info"):
            errors[res["run_id"]] = res.get("error", "")
        if res.get("trace") is not None:
            kept[(name, seed)] = _kept(res, trace_columns)
        partial.write(json.dumps({"run": res["run_id"], "metrics": results[name][seed],
                                  "error": errors.get(res["run_id"])}, sort_keys=True) + "\n")
        partial.flush()
        if bar is not None:
            bar.update(1)

    try:
        with pool:
            finished = pool.run(specs, LOADER, finish)
            where = pool.describe()
    finally:
        partial.close()
        if bar is not None:
            bar.close()
    if not finished:   # nothing more is written: the finished runs are in runs/metrics.partial.jsonl
        raise KeyboardInterrupt("the report's runs were stopped")
    (runs / RUNS_FILE).write_text(json.dumps({"runs": {f"{n}/seed_{s}": m for n, d in results.items()
                                                       for s, m in d.items()},
                                              "errors": errors}, indent=1, sort_keys=True) + "\n")
    _save_traces(runs / TRACES_FILE, kept)
    (runs / PARTIAL_FILE).unlink(missing_ok=True)
    results["_errors"] = errors
    results["_traces"] = kept
    results["_where"] = f"{'native FMI 2.0 builds' if native else 'Python FMUs'} in {where}"
    results["_blocks"] = "native FMI 2.0 builds" if native else "Python FMUs"
    return results


def _kept(res: dict, accept=None):
    """The rows a run kept, as api.Results; only the columns ``accept(name)`` is true for."""
    from quadrotor_cosim.system.api import Results
    tr = res["trace"]
    cols, data = tr["columns"], tr["data"]
    if accept is not None:
        idx = [i for i, c in enumerate(cols) if i == 0 or accept(c)]
        cols, data = [cols[i] for i in idx], data[:, idx]
    return Results(cols, {c: tr["units"].get(c, "") for c in cols}, data, res["info"])


def _save_traces(path: Path, kept: dict) -> None:
    import json

    import numpy as np
    arrays = {f"t{i}": r.data for i, r in enumerate(kept.values())}
    index = [{"name": n, "seed": s, "columns": r.columns, "units": r.units} for (n, s), r in kept.items()]
    np.savez_compressed(path, index=np.array(json.dumps(index)), **arrays)


def load_runs(jobs: dict, out: Path) -> dict:
    """The output of run_seeds rebuilt from DIR/runs/ (metrics.json, traces.npz): the report's
    text, tables and figures again without running."""
    import json

    import numpy as np
    from quadrotor_cosim.system.api import Results
    runs = Path(out) / "runs"
    saved = json.loads((runs / RUNS_FILE).read_text())
    results: dict = {name: {} for name in jobs}
    errors = dict(saved.get("errors", {}))
    for name, job in jobs.items():
        for seed in job.seeds:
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
