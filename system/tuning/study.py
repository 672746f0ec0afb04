"""The study driver: Optuna's ask/tell interface, candidates evaluated on the ensemble driver.

A study lives in ``DIR/study.journal`` (Optuna's JournalStorage, file backend). It advances in
batches of ``batch`` candidates: ask them all, run every candidate on every tuning seed (one run
each, in batched tasks on the workers, system/engine/ensemble.py), then tell the results in ask
order. The sampler is re-created before each batch
with a seed derived from the spec's ``sampler_seed`` and the number of finished candidates, so
the candidates depend on the spec and the history only: not on how many workers there are, in
which order they finish, or whether the study was interrupted and resumed.

Interruption (SIGINT/SIGTERM): the candidates in flight are marked failed (user attribute
listed in the study's
user attribute ``interrupted``) and enqueued again, so ``--resume`` evaluates them first; every told candidate
is kept. A study killed outright leaves them RUNNING; ``--resume`` treats those the same way.
"""
from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import Callable, Optional

from .objective import outcome
from .spec import Spec, TuneError

STUDY_NAME = "tune"
JOURNAL = "study.journal"


def check_stop():
    """The one signal policy (system/engine/signals.py): a request stops between batches."""
    from quadrotor_cosim.system.engine import signals
    if signals.stop_requested():
        raise KeyboardInterrupt(f"signal {signals.received()}")


def _optuna():
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    return optuna


def storage(out: Path):
    optuna = _optuna()
    from optuna.storages.journal import JournalFileBackend
    return optuna.storages.JournalStorage(JournalFileBackend(str(Path(out) / JOURNAL)))


def make_sampler(spec: Spec, seed: int):
    optuna = _optuna()
    if spec.sampler == "tpe":
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=spec.startup_trials,
                                          multivariate=True, constant_liar=True)
    if spec.sampler == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=seed, n_startup_trials=1,
                                            warn_independent_sampling=False)
    return optuna.samplers.NSGAIISampler(seed=seed, population_size=spec.population)


def batch_seed(spec: Spec, done: int) -> int:
    return (spec.sampler_seed * 1_000_003 + done) % (2 ** 32)


def distributions(spec: Spec) -> dict:
    from optuna.distributions import FloatDistribution
    return {n: FloatDistribution(p.low, p.high, log=p.log) for n, p in spec.space.items()}


def run_tasks(pool, tasks: list[dict], tag: str) -> list[dict]:
    """Every task run on the pool (adapter.evaluate); results in the order of tasks."""
    from .adapter import evaluate
    check_stop()
    return evaluate(pool, tasks, tag)


def counts(study) -> dict:
    from optuna.trial import TrialState
    trials = study.get_trials(deepcopy=False)
    return {s.name.lower(): sum(t.state == s for t in trials) for s in TrialState}


def _requeue(study, number: int, params: dict, attrs: dict) -> None:
    """Mark an unfinished candidate failed (listed in the study's ``interrupted``) and
    enqueue its parameters again."""
    from optuna.trial import TrialState
    study.set_user_attr("interrupted", sorted(set(study.user_attrs.get("interrupted", [])) | {number}))
    study.tell(number, state=TrialState.FAIL)
    keep = {k: v for k, v in attrs.items() if k == "origin"}
    keep["requeued_from"] = number
    study.enqueue_trial(dict(params), user_attrs=keep)


def open_study(spec: Spec, out: Path, resume: bool):
    """Create (enqueueing the baseline and the spec's starting points) or load the study."""
    optuna = _optuna()
    from optuna.trial import TrialState
    st = storage(out)
    n_obj = len(spec.objectives)
    if resume:
        try:
            study = optuna.load_study(study_name=STUDY_NAME, storage=st)
        except KeyError:
            raise TuneError(f"{out / JOURNAL}: holds no study {STUDY_NAME!r}") from None
        if study.user_attrs.get("fingerprint") != spec.fingerprint():
            raise TuneError(f"{out / JOURNAL}: the study was made from another spec (or law); "
                            "resume it with the same spec, or use another --out")
        for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):   # killed outright
            _requeue(study, t.number, t.params, t.user_attrs)
        return study
    study = optuna.create_study(study_name=STUDY_NAME, storage=st, directions=["minimize"] * n_obj)
    study.set_user_attr("fingerprint", spec.fingerprint())
    study.set_user_attr("spec", spec.path.name)
    study.set_user_attr("law", spec.law)
    study.set_user_attr("objectives", [o.name for o in spec.objectives])
    if spec.start_from_baseline and all(v is not None for v in spec.baseline.values()):
        study.enqueue_trial(dict(spec.baseline), user_attrs={"origin": "baseline"})
    for e in spec.enqueue:
        study.enqueue_trial(dict(e), user_attrs={"origin": "enqueued"})
    return study


def run_study(spec: Spec, out: Path, pool, trials: int, resume: bool = False,
              on_batch: Optional[Callable] = None, log=sys.stderr):
    """Advance the study until ``trials`` candidates are told (COMPLETE); returns the study."""
    study = open_study(spec, out, resume)
    dists = distributions(spec)
    while True:
        check_stop()
        done = counts(study)["complete"]
        if done >= trials:
            break
        n = min(spec.batch, trials - done)
        study.sampler = make_sampler(spec, batch_seed(spec, done))
        asked, told = [], set()
        try:
            for _ in range(n):
                asked.append(study.ask(dists))
            tasks = []
            for trial in asked:
                for seed in spec.seeds:
                    tasks.append({"scenario": str(spec.scenario),
                                  "overrides": spec.overrides(dict(trial.params), seed),
                                  "native": spec.native})
            results = run_tasks(pool, tasks, f"t{asked[0].number}")
            k = len(spec.seeds)
            for i, trial in enumerate(asked):
                oc = outcome(spec, dict(zip(spec.seeds, results[i * k:(i + 1) * k])))
                trial.set_user_attr("per_seed", {str(s): r for s, r in oc.per_seed.items()})
                trial.set_user_attr("scores", oc.scores)
                trial.set_user_attr("feasible", oc.feasible)
                trial.set_user_attr("reason", oc.reason)
                study.tell(trial, oc.told(spec))
                told.add(trial.number)
        except BaseException:
            for trial in asked:
                if trial.number not in told:
                    _requeue(study, trial.number, dict(trial.params), dict(trial.user_attrs))
            raise
        if on_batch is not None:
            on_batch(study)
        if log is not None:
            from .outputs import best_trial
            best = best_trial(study, spec)
            c = counts(study)
            text = (f"best so far: trial {best.number}, " + ", ".join(
                f"{o.name} {s:.5g}" for o, s in zip(spec.objectives, best.user_attrs["scores"]))
                if best is not None else "no feasible candidate yet")
            print(f"[{spec.law}] {c['complete']}/{trials} candidates ({c['fail']} interrupted); {text}",
                  file=log, flush=True)
    return study
