"""Verdicts over many noise seeds: paired differences, Student t confidence intervals, the rule.

Every claim of the report compares two sides (two controllers, two filters, or ours against the
paper's printed number) run with the same seeds 1..n, so each pair of runs sees the same noise
sequence (the ``seed`` of the scenario drives the disturbance generator). For a claim the
quantity is the per-seed paired difference d_k = a_k - b_k; its mean and the 95 % confidence
interval of that mean from Student's t with n - 1 degrees of freedom:

    mean(d) +/- t_{0.975, n-1} * s_d / sqrt(n)

(s_d the sample standard deviation of the d_k). ``VERDICT_RULE`` states how an interval becomes
a verdict; it is printed in the report. The runs go through the sweep engine's task function
(``system.engine.sweep.run_task``) on a Dask cluster: a LocalCluster of worker processes or an
existing scheduler.
"""
from __future__ import annotations

import math
import os
import re
import shutil
import sys
import time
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


def run_seed(scenario: str, overrides: dict, out_dir) -> dict:
    """A sweep task (``system.engine.sweep.run_task`` runner): one scenario, one seed, no plots.
    A run that diverges is a result: its metrics up to the failure are returned with
    ``completed = 0``. ``cpu_s`` is this process's CPU time for the run (load-independent, unlike
    the wall time). results.csv is kept for seed 1 only (the figures; the others would take
    10 MB each)."""
    import json
    from quadrotor_cosim.system.engine import SimulationError
    from quadrotor_cosim.system.run import run_file
    out_dir = Path(out_dir)
    cpu0 = time.process_time()
    try:
        info = run_file(scenario, overrides, out_dir)
    except SimulationError:
        metrics = out_dir / "metrics.json"
        if not metrics.is_file():
            raise
        info = json.loads(metrics.read_text())
    info.update(_outcome(info), cpu_s=time.process_time() - cpu0)
    (out_dir / "seed_run.json").write_text(json.dumps({"cpu_s": info["cpu_s"]}) + "\n")
    if overrides.get("seed") != 1:
        for name in ("results.csv", "results.incomplete.csv"):
            (out_dir / name).unlink(missing_ok=True)
    return info


def load_runs(scenario_files: dict, seeds: list[int], out: Path) -> dict:
    """The output of run_seeds rebuilt from the run folders a previous run_seeds left in out
    (metrics.json of every run): the report's text and tables again without running."""
    import json
    from quadrotor_cosim.system.engine.sweep import flatten_metrics
    results: dict = {name: {} for name in scenario_files}
    errors = {}
    for name in scenario_files:
        for seed in seeds:
            folder = out / "runs" / name / f"seed_{seed}"
            try:
                info = json.loads((folder / "metrics.json").read_text())
            except (OSError, ValueError) as e:
                results[name][seed] = None
                errors[f"{name}/seed_{seed}"] = f"no metrics: {e}"
                continue
            info.update(_outcome(info))
            side = folder / "seed_run.json"
            if side.is_file():
                info.update(json.loads(side.read_text()))
            results[name][seed] = flatten_metrics(info)
    results["_errors"] = errors
    return results


RUNNER = "quadrotor_cosim.system.quadrotor.statistics:run_seed"


def run_seeds(scenario_files: dict, seeds: list[int], out: Path, stop_time: Optional[float] = None,
              workers: int = 2, scheduler: Optional[str] = None, serial: bool = False,
              progress: bool = True) -> dict:
    """Run every scenario once per seed; returns {scenario name: {seed: flat metrics}} (flat as
    in sweep.csv: 'estimation_rmse.vx', ...; a failed run maps to None, its error under
    '_errors'). scenario_files: {scenario name: path}. Run folders: out/runs/<name>/seed_<k>/."""
    from quadrotor_cosim.system.engine.sweep import run_task
    specs = []
    for name, path in scenario_files.items():
        for seed in seeds:
            folder = out / "runs" / name / f"seed_{seed}"
            if folder.exists():
                shutil.rmtree(folder)
            ov = {"seed": seed}
            if stop_time is not None:
                ov["stop_time"] = stop_time
            specs.append({"run_id": f"{name}/seed_{seed}", "runner": RUNNER, "scenario": str(path),
                          "overrides": ov, "out_dir": str(folder.resolve()), "_key": (name, seed)})
    results: dict = {name: {} for name in scenario_files}
    errors: dict = {}
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(specs), unit="run", desc="report", file=sys.stderr, mininterval=0.5)

    def finish(spec, res):
        name, seed = spec["_key"]
        if res.get("status") == "ok":
            results[name][seed] = res["metrics"]
        else:
            results[name][seed] = None
            errors[spec["run_id"]] = res.get("error", "")
        if bar is not None:
            bar.update(1)

    client = cluster = None
    try:
        if serial:
            for spec in specs:
                finish(spec, run_task(spec))
        else:
            from dask.distributed import as_completed
            from quadrotor_cosim.system.engine.sweep import open_client
            client, cluster = open_client(scheduler, workers, connect_timeout=30.0)
            futures = {client.submit(run_task, {k: v for k, v in s.items() if k != "_key"},
                                     key=f"qcosim-report-{s['run_id']}-{os.getpid()}", pure=False,
                                     retries=0): s for s in specs}
            for fut in as_completed(futures):
                try:
                    res = fut.result()
                except Exception as e:  # noqa: BLE001 - e.g. a lost worker: the run failed
                    res = {"status": "failed", "error": f"{type(e).__name__}: {e}"}
                finish(futures[fut], res)
    finally:
        if bar is not None:
            bar.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    results["_errors"] = errors
    return results
