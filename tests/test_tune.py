"""system/tune.py: a tiny real study on a LocalCluster of 2 worker processes improves on a bad
start, resumes, is independent of the worker count, survives SIGINT; bad specs exit 2."""
from __future__ import annotations

import csv
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
TUNE = ROOT / "system" / "tune.py"
BAD = {"K1": 0.001, "K2": 0.1}     # the lower corner: slow position loop (far from Table 2)

TINY = """description = "tiny study for the tests"
scenario = "short.toml"
seeds = [1, 2]
holdout_seeds = [11, 12]
trials = 4
batch = 2
start_from_baseline = false
sampler_seed = 3

[objective]
terms = {{ "tracking_position_rmse_m" = 1.0 }}

[tune.K1]
keys = ["parameters.controller.K1_*"]
low = 0.001
high = 2.0
log = true

[tune.K2]
keys = ["parameters.controller.K2_*"]
low = 0.1
high = 10.0
log = true

[[enqueue]]
K1 = {K1}
K2 = {K2}
"""


def write_spec(folder: Path, text: str = TINY, **fmt) -> Path:
    """The spec and its base scenario: the default one cut to 3 s (validation runs too)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "short.toml").write_text(
        f'extends = "{(ROOT / "scenarios" / "default.toml").as_posix()}"\nstop_time = 3.0\n')
    p = folder / "spec.toml"
    p.write_text(text.format(**{**BAD, **fmt}))
    return p


def tune(*args, timeout=300):
    return subprocess.run([sys.executable, str(TUNE), *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def rows(out: Path) -> list[dict]:
    with open(out / "evaluations.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def told(out: Path) -> list[tuple]:
    """(K1, K2, score or None when infeasible) of the completed candidates, in trial order."""
    return [(float(r["K1"]), float(r["K2"]), float(r["score.score"]) if r["score.score"] else None)
            for r in rows(out) if r["state"] == "complete"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    base = tmp_path_factory.mktemp("tune")
    spec = write_spec(base / "spec")
    out = base / "study"
    t0 = time.perf_counter()
    p = tune(spec, "--out", out, "--workers", 2)
    assert p.returncode == 0, p.stderr[-2000:]
    return {"spec": spec, "out": out, "wall": time.perf_counter() - t0, "base": base}


@pytest.mark.slow
def test_tiny_study_improves_on_a_bad_start(tiny):
    out = tiny["out"]
    r = rows(out)
    assert [x["trial"] for x in r] == ["0", "1", "2", "3"]
    assert r[0]["origin"] == "enqueued"
    assert (float(r[0]["K1"]), float(r[0]["K2"])) == (BAD["K1"], BAD["K2"])
    assert all(x["seed1.status"] == "ok" and x["seed2.status"] == "ok" for x in r)
    scores = [float(x["score.score"]) for x in r]
    # the robust score is mean + 1 std of the per-seed objective values
    per = [[float(x["seed1.score"]), float(x["seed2.score"])] for x in r]
    for s, (a, b) in zip(scores, per):
        m = (a + b) / 2
        assert s == pytest.approx(m + abs(a - b) / 2 ** 0.5, rel=1e-12)
    assert min(scores[1:]) < scores[0]
    # best.toml is the best candidate, as a scenario overlay run.py accepts
    from quadrotor_cosim.system.project import load_scenario
    best = min(range(4), key=lambda i: scores[i])
    sc = load_scenario(out / "best.toml")
    ctrl = sc.data["parameters"]["controller"]
    assert ctrl["K1_x"] == ctrl["K1_y"] == ctrl["K1_z"] == float(r[best]["K1"])
    assert ctrl["K2_z"] == float(r[best]["K2"])
    assert ctrl["law"] == "bioinspired"
    assert Path(sc.data["ssd"]).name == "quadrotor.ssd"     # extends the base scenario
    assert (out / "convergence.png").stat().st_size > 0
    val = (out / "validation.md").read_text()
    assert "| base | objective.score | 2 |" in val
    with open(out / "validation.csv", newline="") as fh:
        v = list(csv.DictReader(fh))
    assert sorted({(x["candidate"], x["seed"]) for x in v}) == [
        ("baseline", "11"), ("baseline", "12"), ("tuned", "11"), ("tuned", "12")]
    assert not (out / "runs").exists()


@pytest.mark.slow
def test_resume_continues_the_same_study(tiny):
    out = tiny["out"]
    before = told(out)
    p = tune(tiny["spec"], "--out", out, "--resume", "--trials", 6, "--no-validate")
    assert p.returncode == 0, p.stderr[-2000:]
    after = told(out)
    assert len(after) == 6
    assert after[:4] == before


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) for the native FMUs")
def test_same_candidates_on_one_worker_with_native_blocks(tiny):
    """The same spec on 1 worker with the native C blocks gives exactly the candidates and
    scores of the 2-worker Python study: neither the worker count nor the blocks change it."""
    out = tiny["base"] / "one_worker_native"
    p = tune(tiny["spec"], "--out", out, "--workers", 1, "--no-validate", "--native")
    assert p.returncode == 0, p.stderr[-2000:]
    assert told(out) == told(tiny["out"])[:4]


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) for the native FMUs")
def test_native_run_gives_the_metrics_of_the_python_run(tmp_path):
    """One short tuning run through the adapter: every metric the tuner reads is the same
    number with the native FMI 2.0 and 3.0 blocks as with the Python ones."""
    from quadrotor_cosim.system.tuning import adapter
    over = {"stop_time": 1.0, "plots": False, "seed": 7, "metrics": {"transient": 0.5},
            "parameters": {"controller": {"K1_x": 0.3, "law": "conventional"}}}
    with adapter.Pool(1) as pool:
        runs = adapter.evaluate(pool, [{"scenario": str(ROOT / "scenarios" / "default.toml"), "overrides": over,
                                        "native": n} for n in adapter.NATIVE_CHOICES], "native")
    res = dict(zip(adapter.NATIVE_CHOICES, runs))
    for n, r in res.items():
        assert r["status"] == "ok", (n, r["error"])
    py = res[0]["metrics"]
    assert {"tracking_position_rmse_after_transient_m", "torque_total_variation",
            "saturated_share", "peak_tilt_rad"} <= set(py) and len(py) > 30
    assert res[2]["metrics"] == py
    assert res[3]["metrics"] == py


@pytest.mark.slow
def test_sigint_loses_only_the_candidates_in_flight(tiny):
    """Interrupted after the first batch: exit 130; --resume re-runs what was in flight and
    ends with the same candidates as the uninterrupted (4 then resumed to 6) study."""
    out = tiny["base"] / "interrupted"
    proc = subprocess.Popen([sys.executable, str(TUNE), str(tiny["spec"]), "--out", str(out),
                             "--trials", "6", "--no-validate"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if (out / "evaluations.csv").exists() and len(rows(out)) >= 2:
            break
        time.sleep(0.1)
    assert proc.poll() is None, proc.communicate()[1][-2000:]
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err
    first = told(out)
    assert len(first) >= 2
    p = tune(tiny["spec"], "--out", out, "--resume", "--trials", 6, "--no-validate")
    assert p.returncode == 0, p.stderr[-2000:]
    assert told(out) == told(tiny["out"])       # 6 candidates, as without the interruption
    r = rows(out)
    assert all(x["state"] in ("complete", "interrupted") for x in r)


# ----------------------------------------------------------------------------- bad specs
def _replace(old, new):
    assert old in TINY
    return TINY.replace(old, new)


BAD_SPECS = {
    "unknown parameter": (_replace('"parameters.controller.K1_*"', '"parameters.controller.K9_*"'),
                          ["tune.K1.keys", "K9_*"]),
    "unknown component": (_replace('"parameters.controller.K1_*"', '"parameters.autopilot.K1_*"'),
                          ["tune.K1.keys", "autopilot"]),
    "empty bounds": (_replace("low = 0.001\nhigh = 2.0", "low = 0.5\nhigh = 0.5"), ["tune.K1", "empty"]),
    "inverted bounds": (_replace("low = 0.001\nhigh = 2.0", "low = 2.0\nhigh = 0.001"), ["tune.K1", "inverted"]),
    "log bounds <= 0": (_replace("low = 0.001\nhigh = 2.0", "low = 0.0\nhigh = 2.0"), ["tune.K1", "log"]),
    "unknown metric": (_replace('"tracking_position_rmse_m"', '"tracking_rmse_total"'),
                       ["objective.terms.tracking_rmse_total", "unknown metric"]),
    "unknown key": ("budget = 3\n" + TINY, ["'budget'"]),
    "holdout overlaps": (_replace("holdout_seeds = [11, 12]", "holdout_seeds = [2, 12]"), ["holdout_seeds"]),
    "enqueue outside bounds": (_replace("K1 = {K1}", "K1 = 5.0"), ["enqueue[0].K1"]),
    "native not a version": ('native = 4\n' + TINY, ["'native'", "FMI version"]),
}


@pytest.mark.parametrize("case", sorted(BAD_SPECS))
def test_bad_spec_exits_2_naming_the_key(case, tmp_path, capsys):
    from quadrotor_cosim.system.tune import main
    text, words = BAD_SPECS[case]
    spec = write_spec(tmp_path / "spec", text)
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err
    for w in words:
        assert w in err, err
    assert not out.exists()


@pytest.mark.slow
def test_existing_study_needs_resume(tiny, capsys):
    from quadrotor_cosim.system.tune import main
    assert main([str(tiny["spec"]), "--out", str(tiny["out"])]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([str(tiny["spec"]), "--out", str(tiny["base"] / "none"), "--resume"]) == 2
    assert "no study to resume" in capsys.readouterr().err
    assert not (tiny["base"] / "none").exists()


# ----------------------------------------------------------------------------- pieces
def test_outcome_scores_and_constraints(tmp_path):
    from quadrotor_cosim.system.tuning.objective import outcome
    from quadrotor_cosim.system.tuning.spec import load_spec
    spec = load_spec(write_spec(tmp_path / "spec"))
    ok = {"status": "ok", "metrics": {"tracking_position_rmse_m": 1.0, "peak_tilt_rad": 0.2,
                                      "saturated_share": 0.0}}
    oc = outcome(spec, {1: ok, 2: {**ok, "metrics": {**ok["metrics"], "tracking_position_rmse_m": 3.0}}})
    assert oc.feasible and oc.scores == [pytest.approx(2.0 + 2 ** 0.5)]   # mean + 1 std
    tilted = {**ok, "metrics": {**ok["metrics"], "peak_tilt_rad": 1.6}}
    oc = outcome(spec, {1: ok, 2: tilted})
    assert not oc.feasible and "peak tilt" in oc.reason and oc.told(spec) == [spec.failure_score]
    sat = {**ok, "metrics": {**ok["metrics"], "saturated_share": 0.5}}
    assert "saturated share" in outcome(spec, {1: sat, 2: ok}).reason
    failed = {"status": "failed", "error": "SimulationError: divergence", "metrics": {}}
    oc = outcome(spec, {1: ok, 2: failed})
    assert not oc.feasible and oc.scores == [None] and "divergence" in oc.reason


def test_saturated_share_is_measured(tmp_path):
    """The adapter records controller.saturated: a rotor limit near hover thrust saturates; the
    streamed share is the share of the rows of a single run that records the same output."""
    import numpy as np

    from quadrotor_cosim.system.engine.results import read_csv
    from quadrotor_cosim.system.project import load_scenario
    from quadrotor_cosim.system.run import run_scenario
    from quadrotor_cosim.system.tuning import adapter
    over = {"stop_time": 2.0, "plots": False, "parameters": {"controller": {"omega_max": 206.0}}}
    task = {"scenario": str(ROOT / "scenarios" / "default.toml"), "overrides": over}
    off = {**over, "parameters": {"controller": {"omega_max": 0.0}}}
    with adapter.Pool(1) as pool:
        r, r0 = adapter.evaluate(pool, [task, {**task, "overrides": off}], "sat")
    assert r["status"] == "ok", r["error"]
    assert 0.1 < r["metrics"]["saturated_share"] <= 1.0
    assert r0["metrics"]["saturated_share"] == 0.0
    info = run_scenario(load_scenario(ROOT / "scenarios" / "default.toml", {**over, "outputs": [adapter.SATURATED]}),
                        tmp_path / "single", plots=False)
    cols, data = read_csv(tmp_path / "single" / info["results"])
    assert r["metrics"]["saturated_share"] == float(np.mean(data[:, cols.index(adapter.SATURATED)] > 0.5))


def test_paired_confidence_interval():
    from scipy import stats
    from quadrotor_cosim.system.tuning.validate import paired
    rows = [{"candidate": c, "scenario": "base", "seed": s, "status": "ok", "m": v}
            for c, vals in (("a", [1.0, 2.0, 4.0]), ("b", [2.0, 2.5, 4.0])) for s, v in zip((1, 2, 3), vals)]
    rows.append({"candidate": "a", "scenario": "base", "seed": 4, "status": "failed", "m": None})
    rows.append({"candidate": "b", "scenario": "base", "seed": 4, "status": "ok", "m": 9.0})
    c = paired(rows, "a", "b", "base", "m")
    d = [-1.0, -0.5, 0.0]
    h = stats.t.ppf(0.975, 2) * stats.tstd(d) / 3 ** 0.5
    assert c["n"] == 3 and c["dropped"] == 1
    assert c["diff"] == pytest.approx(-0.5) and c["ci_low"] == pytest.approx(-0.5 - h)
    assert c["ci_high"] == pytest.approx(-0.5 + h)


@pytest.mark.slow
def test_two_objective_study_writes_the_pareto_front(tmp_path):
    text = _replace('[objective]\nterms = {{ "tracking_position_rmse_m" = 1.0 }}',
                    '[[objectives]]\nname = "tracking"\nterms = {{ "tracking_position_rmse_m" = 1.0 }}\n'
                    '[[objectives]]\nname = "smoothness"\nterms = {{ "torque_total_variation" = 1.0 }}')
    text = text.replace("batch = 2", "batch = 4\npopulation = 4")
    spec = write_spec(tmp_path / "spec", text)
    out = tmp_path / "out"
    p = tune(spec, "--out", out, "--workers", 1, "--no-validate")
    assert p.returncode == 0, p.stderr[-2000:]
    with open(out / "pareto.csv", newline="") as fh:
        front = list(csv.DictReader(fh))
    r = {x["trial"]: x for x in rows(out)}
    pts = [(float(x["score.tracking"]), float(x["score.smoothness"])) for x in r.values() if x["feasible"] == "True"]
    assert front
    for f in front:        # nothing dominates a front member
        a = (float(f["score.tracking"]), float(f["score.smoothness"]))
        assert not any(b[0] <= a[0] and b[1] <= a[1] and b != a for b in pts)
    assert (out / "pareto.png").stat().st_size > 0 and (out / "best.toml").is_file()


# ----------------------------------------------------------------------------- report section
FIXTURE = ROOT / "tests" / "fixtures" / "tuning_compare"   # the layout tune.py --compare writes
REPORT = "# Report\n\nintro\n\n## Remark 7\n\ntable\n\n## Figures\n\n![f](f.png)\n\n## Runs\n\n- a\n"


def test_report_tuning_section_is_inserted_then_replaced(tmp_path, capsys):
    """--tuning DIR --tuning-only puts comparison.md (headings one level down) and the two
    convergence figures into an existing report.md before its figures, keeping every other
    byte; a second call replaces the section between its markers."""
    from quadrotor_cosim.system.quadrotor.report.command import main
    from quadrotor_cosim.system.tuning import report_section as rs
    report = tmp_path / "report.md"
    report.write_text(REPORT)
    tuning = tmp_path / "compare"
    shutil.copytree(FIXTURE, tuning)
    assert main(["--out", str(tmp_path), "--tuning", str(tuning), "--tuning-only"]) == 0
    text = report.read_text()
    head, rest = text.split(rs.BEGIN + "\n")
    section, tail = rest.split(rs.END + "\n")
    assert head == REPORT.split("## Figures")[0] and tail == "\n## Figures" + REPORT.split("## Figures")[1]
    assert section.startswith(rs.HEADING + "\n")
    assert "## Equal-budget comparison of the two laws" not in section   # its heading replaced
    assert "\n### Tuned bioinspired vs tuned conventional\n" in section   # a subsection of it
    assert "| base | fixture_metric | 2 | 1 | 2 | -1 [-2, -0.5] |" in section
    assert "`compare/comparison.md`" in section and str(tmp_path) not in section   # no machine path
    for law in ("bioinspired", "conventional"):
        name = rs.FIGURE.format(law=law)
        assert f"![{name}]({name})" in section
        assert (tmp_path / name).read_bytes() == (FIXTURE / law / "convergence.png").read_bytes()
    (tuning / "comparison.md").write_text("## Equal-budget comparison of the two laws\n\nrerun\n")
    assert main(["--out", str(tmp_path), "--tuning", str(tuning), "--tuning-only"]) == 0
    again = report.read_text()
    assert again.count(rs.HEADING) == 1 and "rerun" in again and "fixture_metric" not in again
    assert again.startswith(head) and again.endswith(tail)
    capsys.readouterr()


def test_report_tuning_section_bad_input_exits_2(tmp_path, capsys):
    from quadrotor_cosim.system.quadrotor.report.command import main
    from quadrotor_cosim.system.tuning import report_section as rs
    report = tmp_path / "report.md"
    assert main(["--out", str(tmp_path), "--tuning", str(FIXTURE), "--tuning-only"]) == 2   # no report
    assert "report.md not found" in capsys.readouterr().err
    report.write_text("# no figures heading\n")
    assert main(["--out", str(tmp_path), "--tuning", str(FIXTURE), "--tuning-only"]) == 2
    assert "'## Figures'" in capsys.readouterr().err
    assert main(["--out", str(tmp_path), "--tuning", str(tmp_path), "--tuning-only"]) == 2   # no comparison.md
    err = capsys.readouterr().err
    assert "comparison.md" in err and rs.MAKE_COMMAND in err
    assert main(["--out", str(tmp_path), "--tuning-only"]) == 2
    assert "--tuning-only needs --tuning" in capsys.readouterr().err
    assert report.read_text() == "# no figures heading\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.md"]
    # without --tuning a full report's section says how to make it
    text = "\n".join(rs.section(None, tmp_path, ROOT))
    assert rs.HEADING in text and rs.MAKE_COMMAND in text and "--tuning-only" in text
