"""The fair tuning comparison (issue 25 item 3): inert parameters are found and left out, the
normalised objective is 1 per term at the baseline, the Pareto comparison's hypervolume and
matched smoothness, the summary's caveats and conclusion follow the numbers; bad specs exit 2."""
from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]

SPEC = """description = "screening and normalising on a short helix"
scenario = "short.toml"
law = "{law}"
seeds = [1, 2]
holdout_seeds = [11, 12]
trials = 2
screen_inert = true

[objective]
terms = {{ "tracking_position_rmse_after_transient_m" = 1.0, "torque_total_variation" = 0.05 }}
normalise = {normalise}
"""


def _spec(folder: Path, law="conventional", normalise="true", text=SPEC):
    from quadrotor_cosim.system.tuning.spec import load_spec
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "short.toml").write_text(f'extends = "{(ROOT / "scenarios" / "default.toml").as_posix()}"\n'
                                       'stop_time = 12.0\n')
    p = folder / "spec.toml"
    p.write_text(text.format(law=law, normalise=normalise))
    return load_spec(p)


@pytest.fixture(scope="module")
def pool():
    from quadrotor_cosim.system.engine.ensemble import Pool
    with Pool(1) as p:
        yield p


@pytest.mark.slow
def test_conventional_law_has_its_shunting_decays_inert(tmp_path, pool):
    """A1-A4 never enter the conventional law (docs/controller.md 2.5): screened out; every
    bioinspired parameter acts."""
    from quadrotor_cosim.system.tuning import prepare
    conv = prepare.prepare(_spec(tmp_path / "c"), pool)
    assert {"A1", "A2", "A3", "A4"} <= set(conv.inert)
    assert not set(conv.inert) & {"K1", "K2", "K3", "K4", "BD1"}
    assert set(conv.space) == set(prepare.prepare(_spec(tmp_path / "c2"), pool).space)   # deterministic
    assert all(n not in conv.space for n in conv.inert) and len(conv.space) + len(conv.inert) == 12
    bio = prepare.prepare(_spec(tmp_path / "b", law="bioinspired"), pool)
    assert bio.inert == [] and len(bio.space) == 12
    assert any("A1, A2, A3, A4" in line for line in prepare.describe(conv))
    assert conv.fingerprint() != _spec(tmp_path / "c3").fingerprint()   # the prepared spec is what resumes check


@pytest.mark.slow
def test_normalised_objective_is_one_per_term_at_the_baseline(tmp_path, pool):
    from quadrotor_cosim.system.tuning import prepare
    from quadrotor_cosim.system.tuning.study import run_tasks
    sp = prepare.prepare(_spec(tmp_path / "n"), pool)
    terms = sp.objectives[0].terms
    assert set(terms) == set(sp.normalisers) == {"tracking_position_rmse_after_transient_m", "torque_total_variation"}
    for m, w in terms.items():
        assert w == pytest.approx((1.0 if m.startswith("tracking") else 0.05) / sp.normalisers[m], rel=1e-15)
    res = run_tasks(pool, [{"scenario": str(sp.scenario), "overrides": sp.overrides({}, s)} for s in sp.seeds], "t")
    per_seed = [sum(terms[m] / (1.0 if m.startswith("tracking") else 0.05) * r["metrics"][m] for m in terms) for r in res]
    assert sum(per_seed) / len(per_seed) == pytest.approx(2.0, rel=1e-12)   # each term's mean is 1 at Table 2


def test_bad_fair_specs_exit_2(tmp_path, capsys):
    from quadrotor_cosim.system.tune import main
    d = tmp_path / "s"
    _spec(d)   # writes short.toml and a good spec
    cases = {"normalise without baseline": (SPEC.replace("trials = 2\n", "trials = 2\nstart_from_baseline = false\n"),
                                            "objective.normalise needs the baseline"),
             "screen_inert not a bool": (SPEC.replace("screen_inert = true", "screen_inert = 1"), "'screen_inert'"),
             "normalise a Pareto front": (SPEC.replace('[objective]\nterms = {{ "tracking_position_rmse_after_transient_m" = 1.0, '
                                                       '"torque_total_variation" = 0.05 }}\nnormalise = {normalise}\n',
                                                       '[[objectives]]\nname = "a"\nterms = {{ "torque_total_variation" = 1.0 }}\n'
                                                       'normalise = true\n[[objectives]]\nname = "b"\nterms = {{ '
                                                       '"tracking_position_rmse_m" = 1.0 }}\n'), "normalise")}
    for case, (text, words) in cases.items():
        (d / "spec.toml").write_text(text.format(law="conventional", normalise="true"))
        out = tmp_path / case.replace(" ", "_")
        assert main([str(d / "spec.toml"), "--out", str(out)]) == 2, case
        err = capsys.readouterr().err
        assert words in err and "\n" not in err.strip(), (case, err)
        assert not out.exists()
    out = tmp_path / "several"
    assert main([str(d / "spec.toml"), str(d / "spec.toml"), "--out", str(out)]) == 2
    assert "--compare" in capsys.readouterr().err and not out.exists()


def test_log_hypervolume_and_matched_smoothness():
    from quadrotor_cosim.system.tuning import fronts
    ref = (0.0, 0.0)   # log10 of (1, 1)
    assert fronts.log_hypervolume([(0.1, 0.1)], ref) == pytest.approx(1.0)
    assert fronts.log_hypervolume([(0.1, 1.0), (1.0, 0.1)], ref) == 0.0          # on the reference: nothing
    two = fronts.log_hypervolume([(0.01, 0.1), (0.1, 0.01)], ref)
    assert two == pytest.approx(2 * 1 + 1 * 1)                                       # a staircase of two steps
    assert fronts.log_hypervolume([(0.01, 0.1), (0.1, 0.01), (0.05, 0.05)], ref) > two
    assert fronts.log_hypervolume([(0.01, 0.1), (0.1, 0.01), (0.2, 0.2)], ref) == pytest.approx(two)  # dominated

    def trial(n, track, smooth, origin="sampler"):
        return SimpleNamespace(number=n, user_attrs={"scores": [track, smooth], "feasible": True, "origin": origin},
                               params={})

    class Study:
        def __init__(self, trials):
            self.trials = trials

        def get_trials(self, deepcopy=False, states=None):
            from optuna.trial import TrialState
            for t in self.trials:
                t.state = TrialState.COMPLETE
            return self.trials

    bio = Study([trial(0, 0.04, 0.9, "baseline"), trial(1, 0.03, 5.0), trial(2, 0.1, 0.3)])
    conv = Study([trial(0, 0.045, 22.0, "baseline"), trial(1, 0.2, 1.0)])
    assert fronts.matched(bio, 1.0).number == 0 and fronts.matched(bio, 0.5).number == 2
    assert fronts.matched(conv, 0.5) is None
    lv = fronts.levels({"bioinspired": bio, "conventional": conv})
    assert lv == pytest.approx([0.9, math.sqrt(0.9 * 22.0), 22.0])


def _c(diff, lo, hi):
    return {"diff": diff, "ci_low": lo, "ci_high": hi, "rel": None, "mean_a": 1.0, "mean_b": 1.0}


def test_summary_states_what_holds_and_what_depends_on_the_objective():
    from quadrotor_cosim.system.tuning import summary, validate
    laws = ["bioinspired", "conventional"]
    lower_a, lower_b = _c(-1, -2, -0.5), _c(1, 0.5, 2)
    single = lambda name, track, tv: {"name": name, "kind": "single", "spec": f"{name}.toml", "objective": "o",  # noqa: E731
                                      "normalised": False, "describe": [],
                                      "tracking": {validate.BASE: track, "helix_disturbance": lower_a},
                                      "tv": tv, "baseline_tracking": lower_a, "baseline_tv": lower_a,
                                      "transfer": {law: {validate.BASE: lower_a, "helix_disturbance": lower_b}
                                                   for law in laws}}
    pareto = {"name": "pareto", "kind": "pareto", "spec": "pareto.toml", "describe": [],
              "fronts": {"levels": [{"level": 1.0, "tracking": lower_a, "smoothness": _c(0, -1, 1)}],
                         "hypervolume": {"bioinspired": 0.8, "conventional": 0.3}}}
    text = "\n".join(summary.markdown([single("shared", lower_a, lower_a), single("normalised", lower_b, lower_a),
                                       pareto], laws))
    assert "Tracking: the ranking depends on the study" in text
    assert "Smoothness: bioinspired is lower in every comparison" in text and "this ranking is robust" in text
    assert "in 4 of 4 cases" in text and "does not transfer" in text
    assert "at matched smoothness the bioinspired law tracks better at every level checked" in text
    assert "normalised: tuned, base scenario: conventional" in text
    same = "\n".join(summary.markdown([single("shared", lower_a, lower_a), pareto], laws))
    assert "Tracking: the bioinspired law tracks better in every comparison" in same
