"""The reproduction report: a short multi-seed run writes every file and statistics entry, its
numbers agree with the runs' own files, the interval and the verdict rule agree with scipy and with
constructed cases, and README's verdict block is the committed report's."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

from quadrotor_cosim.system.quadrotor import statistics as st
from quadrotor_cosim.components.common.interface import RATE_STATES as RATES
from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.system.quadrotor.report.command import main
from quadrotor_cosim.system.quadrotor.report.experiments import EXPERIMENTS
from quadrotor_cosim.system.quadrotor.report.verdicts import README_BEGIN, README_END, readme_block, update_readme

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
SEEDS = 2
VERDICTS = {st.REPRODUCED, st.PARTLY, st.NOT_REPRODUCED, st.INCONCLUSIVE}
QUANTITY_VERDICTS = {st.REPRODUCED, st.EQUAL, st.NOT_REPRODUCED, st.INCONCLUSIVE}
TUNING = ROOT / "tests" / "fixtures" / "tuning_compare"   # a small `tune.py --compare` folder


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    assert main(["--out", str(out), "--seeds", str(SEEDS), "--stop-time", "12", "--tuning", str(TUNING)]) == 0
    return out


@pytest.mark.slow
def test_report_writes_every_file_and_statistics_entry(report_dir):
    for name in ("report.md", "tables.json", "verdicts.md"):
        assert (report_dir / name).is_file(), name
    text = (report_dir / "report.md").read_text()
    tables = json.loads((report_dir / "tables.json").read_text())
    claim_figures = [f"fig_claim_{cid}.png" for cid in tables["statistics"]]
    for fig in ["fig3_paths.png", "fig_table3_errors.png", "fig_table4_errors.png", "fig5_controls_noise.png",
                "fig4_tracking_noise.png", "fig6_tracking_disturbance.png"] + claim_figures:
        assert (report_dir / fig).stat().st_size > 10_000, fig
        assert f"({fig})" in text, fig
    from PIL import Image
    for fig in claim_figures:   # drawn at the printed size: 6.5 in at 200 dpi
        with Image.open(report_dir / fig) as im:
            assert im.size[0] == 1300 and im.size[1] < 2400, (fig, im.size)
    # the equal-budget tuning section (--tuning): comparison.md and both convergence figures, before the figures
    from quadrotor_cosim.system.tuning import report_section as rs
    assert text.index(rs.HEADING) < text.index("## Figures")
    assert "| base | fixture_metric | 2 | 1 | 2 |" in text.split(rs.BEGIN)[1].split(rs.END)[0]
    for law in ("bioinspired", "conventional"):
        assert (report_dir / rs.FIGURE.format(law=law)).is_file() and f"({rs.FIGURE.format(law=law)})" in text
    assert tables["n_seeds"] == SEEDS and tables["seeds"] == [1, 2]
    statistics = tables["statistics"]
    assert len(statistics) >= 20
    for cid in ("table3_fitted", "table3_printed_qr", "table4_direction", "table4_direction_switching",
                "mass_error", "fig5", "fig5_filtered", "fig5_dropped", "figs34", "fig6", "remark7", "table2"):
        assert cid in statistics, cid
    for cid, e in statistics.items():
        assert {"n_seeds", "mean_difference", "ci95", "verdict"} <= set(e), cid
        assert e["n_seeds"] == SEEDS, cid
        assert e["verdict"] in VERDICTS, (cid, e["verdict"])
        assert e["margin"]["text"] and e["margin"]["why"] and e["paper"], cid
        for q in e["quantities"]:
            m, ci = e["mean_difference"][q], e["ci95"][q]
            assert e["verdicts"][q] in QUANTITY_VERDICTS
            if ci is not None:
                assert ci[0] <= m <= ci[1], (cid, q)
            assert len(e["differences"][q]) == SEEDS
        assert e["label"] in (e["verdict"], "consistent after fitting Q/R to Table 3")
        assert f"**{e['label']}** ({cid})" in text
    for key in ("table3", "table4", "mass_error", "literal_qr"):
        for var in EXPERIMENTS[key]:
            assert set(tables[key][var]) == set(STATES)
    assert set(tables["eq36_readings"]) == {"difference", "filtered", "dropped"}
    assert "non-paper reading" in tables["eq36_readings"]["dropped"]["label"]
    saved = json.loads((report_dir / "runs" / st.RUNS_FILE).read_text())["runs"]
    for exp, d in EXPERIMENTS.items():
        for var, fname in d.items():
            for seed in (1, 2):
                assert saved[f"{fname[:-5]}/seed_{seed}"]["completed"] in (0.0, 1.0)
    # no folder per run: the metrics of all runs in one file, the rows of the figures' runs in another
    assert sorted(p.name for p in (report_dir / "runs").iterdir()) == sorted(
        [st.RUNS_FILE, st.TRACES_FILE, "run_info.json"])


def _single_run_metrics(fname: str, seed: int, tmp: Path) -> dict:
    """The metrics of a scenario run one by one as the command line runs it (Python FMUs, files)."""
    from quadrotor_cosim.system.project import SCENARIOS, load_scenario
    from quadrotor_cosim.system.run import run_scenario
    return run_scenario(load_scenario(SCENARIOS / fname, {"seed": seed, "stop_time": 12.0}),
                        tmp / f"{fname[:-5]}_{seed}", plots=False)


@pytest.mark.slow
def test_statistics_agree_with_runs_made_one_by_one(report_dir, tmp_path):
    """The paired difference of a claim is the mean over seeds of the two scenarios' metrics run
    one by one (Python FMUs, a result folder each): the report's runs (native blocks, FMUs reset
    between seeds, metrics streamed) give the same numbers, and so does runs/metrics.json."""
    tables = json.loads((report_dir / "tables.json").read_text())
    saved = json.loads((report_dir / "runs" / st.RUNS_FILE).read_text())["runs"]
    e = tables["statistics"]["table4_direction"]
    single = {(f, k): _single_run_metrics(f, k, tmp_path) for f in (EXPERIMENTS["table4"]["asif"],
                                                                   EXPERIMENTS["table4"]["kf"]) for k in (1, 2)}

    def rmse(fname, seed, s):
        return single[fname, seed]["estimation_rmse"][s] / 1e-4
    bd = e["breakdown"]   # the per-state table beside the claim's aggregate
    for s in RATES:
        d = [rmse(EXPERIMENTS["table4"]["asif"], k, s) - rmse(EXPERIMENTS["table4"]["kf"], k, s) for k in (1, 2)]
        assert bd["mean_difference"][s] == pytest.approx(np.mean(d), rel=1e-12)
        assert bd["differences"][s] == d          # bit for bit
    from quadrotor_cosim.system.quadrotor.report.experiments import noise_sigma
    sigma = noise_sigma(EXPERIMENTS["table4"]["kf"])

    def agg(fname, seed):
        return math.sqrt(sum((single[fname, seed]["estimation_rmse"][s] / sigma[s]) ** 2 for s in STATES) / 12)
    d = [agg(EXPERIMENTS["table4"]["asif"], k) - agg(EXPERIMENTS["table4"]["kf"], k) for k in (1, 2)]
    assert e["quantities"] == ["normalised RMSE"]
    assert e["differences"]["normalised RMSE"] == pytest.approx(d, rel=1e-12)
    for (fname, seed), info in single.items():
        flat = saved[f"{fname[:-5]}/seed_{seed}"]
        for table in ("estimation_rmse", "tracking_rmse", "control_total_variation", "peaks"):
            for k, v in info[table].items():
                assert flat[f"{table}.{k}"] == v, (fname, seed, table, k)
    # the two seeds see different noise, the two filters of one seed the same (paired)
    assert single["estimation_disturbance_x4_kf.toml", 1]["estimation_rmse"]["vx"] != \
        single["estimation_disturbance_x4_kf.toml", 2]["estimation_rmse"]["vx"]


@pytest.mark.slow
def test_metrics_agree_with_numpy_on_the_kept_rows(report_dir):
    """The streamed metrics of the main job, seed 1, against numpy on its rows (runs/traces.npz)."""
    raw = st.load_runs(st.jobs_of({"default": "default.toml"}, [1]), report_dir)
    info = raw["default"][1]
    r = raw["_traces"][("default", 1)]
    c = {n: r.data[:, i] for i, n in enumerate(r.columns)}
    t = c["time"]
    assert t[-1] == 12.0 and len(t) == 1201
    for s in STATES:
        ref = np.sqrt(np.mean((c[f"filter.{s}"] - c[f"plant.{s}"]) ** 2))
        assert info[f"estimation_rmse.{s}"] == pytest.approx(ref, rel=1e-12)
    for a, ref_name in (("x", "x_d"), ("y", "y_d"), ("z", "z_d"), ("psi", "psi_d")):
        e = c[f"plant.{a}"] - c[f"trajectory.{ref_name}"]
        after = t >= 10.0
        assert info[f"tracking_rmse_after_transient.{a}"] == pytest.approx(np.sqrt(np.mean(e[after] ** 2)), rel=1e-12)
    for u in ("thrust", "tau_roll", "tau_pitch", "tau_yaw"):
        tv = np.sum(np.abs(np.diff(c[f"controller.{u}"])))
        assert info[f"control_total_variation.{u}"] == pytest.approx(tv, rel=1e-12)


def test_ci_against_scipy():
    rng = np.random.default_rng(7)
    for n in (2, 5, 20):
        a = rng.normal(1.0, 0.3, n)
        b = a + rng.normal(-0.1, 0.05, n)
        p = st.paired(list(a), list(b))
        d = a - b
        lo, hi = sps.t.interval(0.95, n - 1, loc=d.mean(), scale=sps.sem(d))
        assert p["mean_difference"] == pytest.approx(d.mean(), rel=1e-12)
        assert p["ci95"] == pytest.approx([lo, hi], rel=1e-10)
        ci = sps.ttest_rel(a, b).confidence_interval(0.95)
        assert p["ci95"] == pytest.approx([ci.low, ci.high], rel=1e-10)
        assert p["n_seeds"] == n and p["mean_a"] == pytest.approx(a.mean()) and p["mean_b"] == pytest.approx(b.mean())
    one = st.paired([1.0], [2.0])
    assert one["ci95"] is None and one["mean_difference"] == -1.0


def _stat(diffs):
    return st.paired(list(diffs), [0.0] * len(diffs))


def test_direction_verdict_on_constructed_inputs():
    below = _stat([-1.0, -1.2, -0.9, -1.1])
    above = _stat([1.0, 1.2, 0.9, 1.1])
    around = _stat([-1.0, 1.0, -0.5, 0.6])
    assert st.direction_verdict(below, "negative") == st.REPRODUCED
    assert st.direction_verdict(above, "negative") == st.NOT_REPRODUCED
    assert st.direction_verdict(around, "negative") == st.INCONCLUSIVE
    assert st.direction_verdict(above, "positive") == st.REPRODUCED
    assert st.direction_verdict(below, "positive") == st.NOT_REPRODUCED
    # a mean on the claimed side is not enough: the interval must exclude 0
    weak = _stat([-2.0, 0.5, -1.0, 0.4])
    assert weak["mean_difference"] < 0 and st.direction_verdict(weak, "negative") == st.INCONCLUSIVE
    single = st.direction_verdict(_stat([-1.0]), "negative")
    assert single.startswith(st.SINGLE_SEED) and "on the claimed side" in single
    assert st.direction_verdict(_stat([math.inf, -1.0]), "negative") == st.NOT_REPRODUCED
    with pytest.raises(ValueError):
        st.direction_verdict(below, "lower")
    with pytest.raises(ValueError):
        st.direction_verdict(below, "negative", -0.1)


def test_direction_verdict_with_a_margin():
    """The interval against ±margin: beyond -m on the claimed side reproduced, inside ±m equal
    (not a reproduction), beyond +m not reproduced, across an edge inconclusive."""
    below = _stat([-1.0, -1.2, -0.9, -1.1])          # CI about [-1.22, -0.88]
    assert st.direction_verdict(below, "negative", 0.5) == st.REPRODUCED
    assert st.direction_verdict(below, "negative", 1.0) == st.INCONCLUSIVE    # straddles -1
    assert st.direction_verdict(below, "negative", 2.0) == st.EQUAL
    assert st.direction_verdict(below, "positive", 0.5) == st.NOT_REPRODUCED
    assert st.direction_verdict(below, "positive", 2.0) == st.EQUAL
    small = _stat([0.001, -0.002, 0.0015, -0.0005])   # significant of nothing, far inside ±0.1
    assert st.direction_verdict(small, "negative", 0.1) == st.EQUAL
    tiny = _stat([-0.010, -0.011, -0.012, -0.0105])   # significant, but inside ±0.1: no practical gain
    assert st.direction_verdict(tiny, "negative", 0.0) == st.REPRODUCED
    assert st.direction_verdict(tiny, "negative", 0.1) == st.EQUAL
    assert st.direction_verdict(_stat([-1.0]), "negative", 2.0).endswith("(inside the margin of the claimed side)")


def test_band_verdict_and_combination():
    paper = 10.0    # ±10 % band = ±1.0
    inside = st.paired([10.2, 9.9, 10.1, 10.0], [paper] * 4)
    outside = st.paired([12.0, 12.2, 11.9, 12.1], [paper] * 4)
    edge = st.paired([10.2, 11.6, 10.4, 11.4], [paper] * 4)
    assert st.band_verdict(inside, 0.10 * paper) == st.REPRODUCED
    assert st.band_verdict(outside, 0.10 * paper) == st.NOT_REPRODUCED
    assert st.band_verdict(edge, 0.10 * paper) == st.INCONCLUSIVE
    assert st.band_verdict(st.paired([12.0], [paper]), 0.10 * paper).startswith(st.SINGLE_SEED)
    R, N, I, E, P = st.REPRODUCED, st.NOT_REPRODUCED, st.INCONCLUSIVE, st.EQUAL, st.PARTLY
    assert st.combine([R, R]) == R and st.combine([R, I]) == P and st.combine([R, N, I]) == P
    assert st.combine([N, I]) == N and st.combine([E, I]) == N and st.combine([I, I]) == I
    assert st.combine([R, st.SINGLE_SEED + " (x)"]) == st.SINGLE_SEED


def test_margins_printed_digit_and_aggregates():
    """The equality margin is half a unit of the paper's last printed digit; the estimation
    aggregate is the noise-normalised RMSE; every kind of claim has a margin and a reason."""
    from quadrotor_cosim.system.quadrotor.report import claims as cl
    from quadrotor_cosim.system.quadrotor.report.experiments import noise_sigma, normalised_rmse
    assert cl.printed_half_unit(7.88) == pytest.approx(0.005) and cl.printed_half_unit(24.8) == pytest.approx(0.05)
    assert cl.printed_half_unit(25.0) == pytest.approx(0.05) and cl.printed_half_unit(2.47) == pytest.approx(0.005)
    for m in cl.MARGINS.values():
        assert m.text and m.why and (m.relative is None or 0 <= m.relative < 1)
    sigma = noise_sigma("estimation_disturbance_x4_kf.toml")
    assert sigma["x"] == pytest.approx(1e-3) and sigma["vx"] == pytest.approx(math.sqrt(1e-5))
    assert sigma["phi"] == pytest.approx(math.sqrt(1e-7)) and sigma["psi_dot"] == pytest.approx(1e-3)
    rng = np.random.default_rng(3)
    runs = [{f"estimation_rmse.{s}": float(rng.uniform(0.5, 2.0)) * sigma[s] for s in STATES} for _ in range(3)]
    ref = [float(np.sqrt(np.mean([(r[f"estimation_rmse.{s}"] / sigma[s]) ** 2 for s in STATES]))) for r in runs]
    assert normalised_rmse(runs + [None], sigma)[:3] == pytest.approx(ref, rel=1e-12)
    assert math.isnan(normalised_rmse([None], sigma)[0])


def test_readme_verdict_block_is_the_committed_report():
    """README's generated block equals docs/report/verdicts.md, whose verdicts are tables.json's."""
    committed = (ROOT / "docs" / "report" / "verdicts.md").read_text()
    assert readme_block(ROOT / "README.md") == committed
    tables = json.loads((ROOT / "docs" / "report" / "tables.json").read_text())
    rows = [r for r in committed.splitlines() if r.startswith("| ") and "**" in r]
    assert len(rows) == len(tables["statistics"])
    for e in tables["statistics"].values():   # tables.json sorts its keys: match rows by claim
        row = [r for r in rows if r.startswith(f"| {e['claim'].replace('|', '/')} |")]
        assert len(row) == 1 and f"| **{e['label']}** |" in row[0], e["claim"]
    assert tables["n_seeds"] >= 20


def test_update_readme_rewrites_only_the_block(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{README_BEGIN}\nold table\n{README_END}\nrest\n")
    assert update_readme(readme, "| new |\n") is True
    assert readme.read_text() == f"intro\n{README_BEGIN}\n| new |\n{README_END}\nrest\n"
    assert readme_block(readme) == "| new |\n"
    assert update_readme(readme, "| new |\n") is False


def test_bad_input_exits_2_before_writing(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["--out", str(out), "--seeds", "0"]) == 2
    assert "--seeds" in capsys.readouterr().err
    bare = tmp_path / "README.md"
    bare.write_text("no markers\n")
    assert main(["--out", str(out), "--update-readme", "--readme", str(bare)]) == 2
    err = capsys.readouterr().err
    assert str(bare) in err and "markers" in err
    assert main(["--out", str(out), "--stop-time", "-1"]) == 2
    assert not out.exists()


def test_diverging_experiment_is_kept_and_reported(tmp_path):
    """Table 2 with xi_d_dot dropped diverges; the report's runs keep its metrics up to the
    failure, completed = 0, the time and cause of the failure; nothing else is written."""
    raw = st.run_seeds(st.jobs_of({"table2_literal": ROOT / "scenarios" / "table2_literal.toml"}, [2]), tmp_path,
                       stop_time=25.0, serial=True, progress=False)
    out = raw["table2_literal"][2]
    assert out["completed"] == 0.0 and 10.0 < out["failed_at_s"] < 20.0
    assert "divergence" in out["failure"] and "estimation_rmse.vx" in out
    assert raw["_errors"] == {}
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == [st.RUNS_FILE, st.TRACES_FILE]


def test_kf_bias_formula_matches_a_simulated_filter():
    """Table 4's analysis: a KF (q = r) whose prediction misses a constant acceleration d settles at
    the bias (1 - K) d dt / K; checked by running the filter, also with q != r."""
    from quadrotor_cosim.system.quadrotor.report.analysis import kf_bias, kf_gain, q_over_r_for_bias
    for q_over_r in (1.0, 2.4):
        r = 1e-6
        q = q_over_r * r
        dt, d = 0.01, 1.6
        x_true = x_est = 0.0
        P = 1.0
        for _ in range(5000):
            x_true += d * dt              # the truth drifts (no noise: the bias alone)
            Pm = P + q                    # the filter predicts no drift
            K = Pm / (Pm + r)
            x_est += K * (x_true - x_est)
            P = (1 - K) * Pm
        assert K == pytest.approx(kf_gain(q_over_r), rel=1e-9)
        assert x_true - x_est == pytest.approx(kf_bias(d, dt, q_over_r), rel=1e-9)
        assert q_over_r_for_bias(kf_bias(d, dt, q_over_r), d, dt) == pytest.approx(q_over_r, rel=1e-9)
    assert kf_gain(1.0) == pytest.approx((math.sqrt(5.0) - 1.0) / 2.0, rel=1e-12)


def test_inferred_disturbance_removes_the_random_part():
    """The paper's KF phi_dot 50.0 (Table 4) with its noise-only 7.77 (Table 3) implies d = 0.80
    rad/s2, not the 0.81 of the RMSE taken as all bias."""
    from quadrotor_cosim.system.quadrotor.report.analysis import bias_part, d_for_bias
    assert round(d_for_bias(bias_part(50.0, 7.77) * 1e-4), 2) == 0.80
    assert round(d_for_bias(50.0e-4), 2) == 0.81


def test_report_code_is_split_by_job():
    """Issue 23 item 7: no module of the report over 400 lines, no function over 80."""
    import ast
    folder = ROOT / "system" / "quadrotor" / "report"
    modules = sorted(folder.glob("*.py"))
    assert len(modules) >= 6
    for path in modules:
        text = path.read_text()
        assert len(text.splitlines()) <= 400, path.name
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                assert node.end_lineno - node.lineno + 1 <= 80, f"{path.name}: {node.name}"


@pytest.mark.slow
def test_sensitivity_grids_in_tables_and_report(report_dir):
    """Every grid cell is in tables.json with a verdict, and the report shows the three grids."""
    from quadrotor_cosim.system.quadrotor.report import grids
    sens = json.loads((report_dir / "tables.json").read_text())["sensitivity"]
    text = (report_dir / "report.md").read_text()
    assert "## Sensitivity: the free constants, varied" in text
    for heading in ("### Table 4: disturbance scale × γ", "### Sec 4.3: the size of the mass error",
                    "### Figs 3-5: the eq 36 reading"):
        assert heading in text, heading
    assert set(sens["table4"]) == {c.key for c in grids.CELLS["table4"]}
    for key, e in sens["table4"].items():
        assert set(e["rows"]) == set(RATES), key
        assert all(r["verdict"] in VERDICTS for r in e["rows"].values()), key
        if e["setting"]["scale"] == 0 and e["side"] != "kf":
            assert e["equal_to_kf"]["of"] == len(STATES)
    assert {e["setting"]["scale"] for e in sens["table4"].values()} == {0.0, 1.0, 2.0, 4.0}
    assert set(sens["mass"]) == {c.key for c in grids.CELLS["mass"]}
    for key, e in sens["mass"].items():
        assert e["side"] == "kf" or e["verdict"] in QUANTITY_VERDICTS, key
    assert len(sens["xi_d_dot"]) == len(grids.TAUS) + 2


def test_grid_cells_that_reuse_a_main_run_are_that_run(tmp_path):
    """A cell that reuses a main experiment's runs (instead of running its own) must be the same
    run: its scenario with its parameters gives the experiment's metrics, bit for bit."""
    from quadrotor_cosim.system.quadrotor.report import grids
    reused = [c for cells in grids.CELLS.values() for c in cells if c.reuse and c.scenario]
    assert {c.grid for c in reused} == {"table4", "mass", "xi_d_dot"}
    jobs = {c.job: st.Job(ROOT / "scenarios" / c.scenario, (1,), c.parameters) for c in reused}
    jobs.update(st.jobs_of({f"exp_{c.job}": ROOT / "scenarios" / EXPERIMENTS[c.reuse[0]][c.reuse[1]]
                            for c in reused}, [1]))
    raw = st.run_seeds(jobs, tmp_path, stop_time=3.0, serial=True, progress=False)
    machine = {"wall_time_s", "cpu_s", "realtime_factor"}
    for c in reused:
        own, exp = ({k: v for k, v in raw[name][1].items() if k not in machine} for name in (c.job, f"exp_{c.job}"))
        assert own == exp and "estimation_rmse.vx" in own, c.key
    # and the parameters are not all defaults: a changed one gives other numbers
    changed = st.run_seeds({"g3": st.Job(ROOT / "scenarios" / "estimation_disturbance_x4_asif.toml", (1,),
                                         {"filter": {"gamma": 3.0}})}, tmp_path, stop_time=3.0, serial=True,
                           progress=False)
    x4 = next(c for c in reused if c.key == "scale=4,asif,gamma=5.5")
    assert changed["g3"][1]["estimation_rmse.phi_dot"] != raw[x4.job][1]["estimation_rmse.phi_dot"]


@pytest.mark.slow
def test_reuse_runs_rebuilds_the_same_tables(report_dir, tmp_path):
    """--reuse-runs rebuilds tables.json and verdicts.md from runs/ byte for byte."""
    import shutil
    copy = tmp_path / "copy"
    shutil.copytree(report_dir, copy)
    assert main(["--out", str(copy), "--seeds", str(SEEDS), "--stop-time", "12", "--reuse-runs"]) == 0
    assert (copy / "tables.json").read_bytes() == (report_dir / "tables.json").read_bytes()
    assert (copy / "verdicts.md").read_bytes() == (report_dir / "verdicts.md").read_bytes()
