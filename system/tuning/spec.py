"""Tuning specs (TOML; paths relative to the file): what to tune, how to score, how to search.

See docs/tuning.md for the file format. :func:`load_spec` checks everything (parameter names
against the FMUs, bounds, metric names, seeds) and raises :class:`TuneError` naming the key
before anything is written.
"""
from __future__ import annotations

import copy
import fnmatch
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

from . import adapter

SPEC_KEYS = {
    "description": "text",
    "scenario": "path of the base scenario",
    "law": f"control law to tune: {' or '.join(adapter.LAWS)} (sets {adapter.LAW_KEY})",
    "stop_time": "simulated seconds of every tuning run (default: the scenario's)",
    "seeds": "noise seeds every candidate runs on (K >= 1)",
    "holdout_seeds": "seeds of the validation (not in seeds)",
    "validation_scenarios": "paths of further scenarios the best candidate is validated on",
    "trials": "number of candidates to evaluate",
    "batch": "candidates asked and evaluated together (results do not depend on the workers)",
    "sampler": "tpe, cmaes (one objective) or nsga2 (two objectives)",
    "sampler_seed": "seed of the sampler",
    "startup_trials": "TPE: random candidates before the model (default 10)",
    "population": "NSGA-II population size (default 16)",
    "robust_c": "score = mean + robust_c * std over the seeds (default 1)",
    "failure_score": "value told to the optimiser for an infeasible candidate (default 1e3)",
    "start_from_baseline": "evaluate the base scenario's own values first (default true)",
    "screen_inert": "before the study, run each tuned parameter at its low and high bound (the rest at the "
                    "baseline, first tuning seed) and leave out of the search every one that changes no "
                    "objective or constraint metric at all (default false)",
    "native": "run the native C builds of the blocks: false (default), true or 2 (FMI 2.0), 3 (FMI 3.0)",
    "set": "table of fixed overrides, parameters.<component>.<name> or metrics.<key> = value",
    "tune": "table per tuned parameter: keys, low, high, log",
    "enqueue": "array of tables name = value: candidates evaluated first",
    "objective": "table: terms = { metric = weight }",
    "objectives": "array of two tables: name, terms = { metric = weight } (Pareto mode)",
    "constraints": "table: max_tilt_rad, max_saturated_share, upper = { metric = limit }",
}
TUNE_KEYS = {"keys", "low", "high", "log"}
OBJECTIVE_KEYS = {"name", "terms", "normalise"}
CONSTRAINT_KEYS = {"max_tilt_rad", "max_saturated_share", "upper"}
SAMPLERS = ("tpe", "cmaes", "nsga2")

# Defaults (rules of our own unless a source is named; docs/tuning.md says why)
DEFAULT_OBJECTIVE = {"tracking_position_rmse_after_transient_m": 1.0, "torque_total_variation": 0.05}
DEFAULT_PARETO = [("tracking", {"tracking_position_rmse_after_transient_m": 1.0}),
                  ("smoothness", {"torque_total_variation": 1.0})]
MAX_TILT_RAD = math.pi / 2          # Remark 6: |phi|, |theta| < pi/2
MAX_SATURATED_SHARE = 0.05
DEFAULT_HOLDOUT = list(range(101, 111))
GAIN_RANGE = 10.0                   # default bounds: published value / 10 .. x 10, log scale


def default_space() -> dict:
    """Table 2 gains of one law, one value per level and letter shared by the axes, B = D
    (Table 2 has B = D at every level): 12 parameters."""
    space = {}
    for lvl, (A, B, D, K) in adapter.TABLE2.items():
        for letter, value, keys in (("A", A, [f"A{lvl}_*"]), ("B", B, [f"B{lvl}_*", f"D{lvl}_*"]),
                                    ("K", K, [f"K{lvl}_*"])):
            space[f"{letter}{lvl}" if letter != "B" else f"BD{lvl}"] = Parameter(
                f"{letter}{lvl}" if letter != "B" else f"BD{lvl}",
                [f"parameters.controller.{k}" for k in keys],
                value / GAIN_RANGE, value * GAIN_RANGE, True)
    return space


class TuneError(ValueError):
    """A spec that cannot be run; the message names the file and the key."""


@dataclass
class Parameter:
    name: str
    patterns: list[str]          # dotted keys, '*' matches parameter names
    low: float
    high: float
    log: bool
    keys: list[str] = field(default_factory=list)   # expanded dotted keys


@dataclass
class Objective:
    name: str
    terms: dict[str, float]


@dataclass
class Spec:
    path: Path
    name: str
    scenario: Path
    law: Optional[str]
    stop_time: Optional[float]
    seeds: list[int]
    holdout_seeds: list[int]
    validation_scenarios: list[Path]
    trials: int
    batch: int
    sampler: str
    sampler_seed: int
    startup_trials: int
    population: int
    robust_c: float
    failure_score: float
    start_from_baseline: bool
    fixed: dict                  # dotted -> value ([set] and law)
    space: dict[str, Parameter]
    enqueue: list[dict]
    objectives: list[Objective]
    max_tilt_rad: float
    max_saturated_share: float
    upper: dict[str, float]
    description: str = ""
    native: int = 0              # 0: Python FMUs; 2 / 3: native FMI 2.0 / 3.0 builds (adapter.load)
    baseline: dict = field(default_factory=dict)   # name -> the base scenario's value (or None)
    screen_inert: bool = False   # leave out the parameters with no effect (prepare.screen)
    normalise: bool = False      # each objective term divided by this law's baseline value (prepare.normalisers)
    inert: list = field(default_factory=list)          # the parameters left out (prepare.prepare)
    normalisers: dict = field(default_factory=dict)    # metric -> the baseline's mean over the tuning seeds

    @property
    def metrics(self) -> list[str]:
        """Metrics the score and the constraints read."""
        names = [m for o in self.objectives for m in o.terms]
        names += ["peak_tilt_rad", "saturated_share"] + list(self.upper)
        return list(dict.fromkeys(names))

    def overrides(self, values: dict, seed: Optional[int], stop_time=True) -> dict:
        """Nested scenario overrides of one run: fixed keys, tuned values, seed, stop time."""
        dotted = dict(self.fixed)
        for name, v in values.items():
            for k in self.space[name].keys:
                dotted[k] = v
        if seed is not None:
            dotted["seed"] = seed
        if stop_time and self.stop_time is not None:
            dotted["stop_time"] = self.stop_time
        over = adapter.nest(dotted)
        over["plots"] = False
        return over

    def fingerprint(self) -> str:
        """Hash of everything that defines the study except the number of trials and
        ``native`` (the native blocks are bit-identical to the Python ones,
        tests/test_native_equivalence.py: a study may be resumed with either)."""
        d = {"scenario": self.scenario.name, "law": self.law, "stop_time": self.stop_time,
             "seeds": self.seeds, "batch": self.batch, "sampler": self.sampler,
             "sampler_seed": self.sampler_seed, "startup": self.startup_trials,
             "population": self.population, "robust_c": self.robust_c,
             "failure": self.failure_score, "fixed": self.fixed,
             "space": {n: [p.keys, p.low, p.high, p.log] for n, p in self.space.items()},
             "enqueue": self.enqueue, "start": self.start_from_baseline,
             "objectives": [[o.name, o.terms] for o in self.objectives],
             "constraints": [self.max_tilt_rad, self.max_saturated_share, self.upper]}
        if self.screen_inert or self.normalise:   # (absent before: older studies keep their fingerprint)
            d["prepared"] = [self.screen_inert, self.normalise, self.inert, self.normalisers]
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _int(v, lo=0) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= lo


def _seeds(data, key, where, default=None):
    v = data.get(key, default)
    if not (isinstance(v, list) and v and all(_int(s) for s in v) and len(set(v)) == len(v)):
        raise TuneError(f"{where}: {key!r} must be a non-empty list of distinct non-negative integers")
    return list(v)


def _metric(name, where):
    if name not in adapter.METRICS:
        raise TuneError(f"{where}: unknown metric {name!r}; metrics: {', '.join(adapter.METRICS)}")


def _terms(t, where):
    if not (isinstance(t, dict) and t):
        raise TuneError(f"{where} must be a non-empty table metric = weight")
    for m, w in t.items():
        _metric(m, f"{where}.{m}")
        if not _num(w) or w <= 0:
            raise TuneError(f"{where}.{m}: weight must be a positive number, got {w!r}")
    return {m: float(w) for m, w in t.items()}


def _native(v, where) -> int:
    """The spec's ``native``: false -> 0 (Python FMUs), true -> 2, or 2 / 3 (the FMI version)."""
    if isinstance(v, bool):
        return 2 if v else 0
    if v in (2, 3) and _int(v):
        return v
    raise TuneError(f"{where}: 'native' must be false, true, 2 or 3 (the FMI version), got {v!r}")


def load_spec(path, law: Optional[str] = None, check_fmus: bool = True,
              native: Optional[int] = None) -> Spec:
    """Read and check a spec; ``law`` replaces the spec's (the --compare mode), ``native``
    (0, 2, 3) the spec's ``native`` (the --native / --native-fmi options)."""
    path = Path(path).resolve()
    where = str(path)
    if not path.is_file():
        raise TuneError(f"{where}: tuning spec not found")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise TuneError(f"{where}: malformed TOML: {e}") from None
    bad = sorted(set(data) - set(SPEC_KEYS))
    if bad:
        raise TuneError(f"{where}: unknown key {bad[0]!r}; valid keys: {', '.join(sorted(SPEC_KEYS))}")
    if "scenario" not in data:
        raise TuneError(f"{where}: 'scenario' (path of the base scenario) is missing")
    if not isinstance(data["scenario"], str) or not data["scenario"] or "\0" in data["scenario"]:
        raise TuneError(f"{where}: 'scenario' must be the path of the base scenario (a file name without NUL "
                        f"characters), got {data['scenario']!r}")
    from quadrotor_cosim.system.engine.scenario import locate, shipped_hint
    scenario = locate(data["scenario"], path.parent, "scenario")
    if not scenario.is_file():
        raise TuneError(f"{where}: 'scenario': {data['scenario']} not found (paths are relative to the "
                        f"spec's folder{shipped_hint('scenario')})")
    law = law if law is not None else data.get("law", adapter.LAWS[0])
    if law not in adapter.LAWS:
        raise TuneError(f"{where}: 'law' must be one of {', '.join(adapter.LAWS)}, got {law!r}")
    stop = data.get("stop_time")
    if stop is not None and (not _num(stop) or stop <= 0):
        raise TuneError(f"{where}: 'stop_time' must be a positive number, got {stop!r}")
    seeds = _seeds(data, "seeds", where)
    holdout = _seeds(data, "holdout_seeds", where, DEFAULT_HOLDOUT)
    common = sorted(set(seeds) & set(holdout))
    if common:
        raise TuneError(f"{where}: 'holdout_seeds' must not contain tuning seeds (both have {common})")
    if len(holdout) < 2:
        raise TuneError(f"{where}: 'holdout_seeds' needs at least 2 seeds (confidence intervals)")
    vals = data.get("validation_scenarios", [])
    if not (isinstance(vals, list) and all(isinstance(v, str) for v in vals)):
        raise TuneError(f"{where}: 'validation_scenarios' must be a list of paths")
    validation = []
    for v in vals:
        if "\0" in v:
            raise TuneError(f"{where}: 'validation_scenarios': {v!r}: a path cannot contain a NUL character")
        p = locate(v, path.parent, "scenario")
        if not p.is_file():
            raise TuneError(f"{where}: 'validation_scenarios': {v} not found{shipped_hint('scenario')}")
        validation.append(p)
    ints = {}
    for key, default, lo in (("trials", None, 1), ("batch", 4, 1), ("sampler_seed", 0, 0),
                             ("startup_trials", 10, 0), ("population", 16, 2)):
        v = data.get(key, default)
        if not _int(v, lo):
            raise TuneError(f"{where}: {key!r} must be an integer >= {lo}, got {v!r}")
        ints[key] = v
    robust_c = data.get("robust_c", 1.0)
    if not _num(robust_c) or robust_c < 0:
        raise TuneError(f"{where}: 'robust_c' must be a number >= 0, got {robust_c!r}")
    failure = data.get("failure_score", 1e3)
    if not _num(failure):
        raise TuneError(f"{where}: 'failure_score' must be a finite number, got {failure!r}")
    native = _native(data.get("native", False), where) if native is None else native
    if native not in adapter.NATIVE_CHOICES:
        raise TuneError(f"{where}: native must be one of {adapter.NATIVE_CHOICES}, got {native!r}")
    start = data.get("start_from_baseline", True)
    if not isinstance(start, bool):
        raise TuneError(f"{where}: 'start_from_baseline' must be true or false")
    screen = data.get("screen_inert", False)
    if not isinstance(screen, bool):
        raise TuneError(f"{where}: 'screen_inert' must be true or false")

    # objectives
    normalise = False
    if "objective" in data and "objectives" in data:
        raise TuneError(f"{where}: give either [objective] or [[objectives]], not both")
    if "objectives" in data:
        objs = data["objectives"]
        if not (isinstance(objs, list) and len(objs) in (1, 2) and all(isinstance(o, dict) for o in objs)):
            raise TuneError(f"{where}: [[objectives]] must be one or two tables")
        objectives = []
        for i, o in enumerate(objs):
            w = f"{where}: objectives[{i}]"
            bad = sorted(set(o) - OBJECTIVE_KEYS)
            if bad:
                raise TuneError(f"{w}: unknown key {bad[0]!r}; valid: {', '.join(sorted(OBJECTIVE_KEYS))}")
            name = o.get("name", f"objective{i + 1}")
            if not isinstance(name, str) or not name:
                raise TuneError(f"{w}.name must be a text")
            if "normalise" in o:
                raise TuneError(f"{w}.normalise: a Pareto front does not depend on the scale of an objective; "
                                "give normalise in a single [objective] only")
            objectives.append(Objective(name, _terms(o.get("terms"), f"{w}.terms")))
    elif "objective" in data:
        o = data["objective"]
        if not isinstance(o, dict):
            raise TuneError(f"{where}: [objective] must be a table")
        bad = sorted(set(o) - OBJECTIVE_KEYS)
        if bad:
            raise TuneError(f"{where}: objective: unknown key {bad[0]!r}; valid: {', '.join(sorted(OBJECTIVE_KEYS))}")
        objectives = [Objective(o.get("name", "score"), _terms(o.get("terms"), f"{where}: objective.terms"))]
        normalise = o.get("normalise", False)
        if not isinstance(normalise, bool):
            raise TuneError(f"{where}: objective.normalise must be true or false, got {normalise!r}")
        if normalise and not start:
            raise TuneError(f"{where}: objective.normalise needs the baseline (start_from_baseline = true)")
    else:
        objectives = [Objective("score", dict(DEFAULT_OBJECTIVE))]
    sampler = data.get("sampler", "nsga2" if len(objectives) == 2 else "tpe")
    if sampler not in SAMPLERS:
        raise TuneError(f"{where}: 'sampler' must be one of {', '.join(SAMPLERS)}, got {sampler!r}")
    if (sampler == "nsga2") != (len(objectives) == 2):
        raise TuneError(f"{where}: 'sampler' {sampler!r} does not fit {len(objectives)} objective(s): "
                        "nsga2 for two [[objectives]], tpe or cmaes for one")

    # constraints
    cons = data.get("constraints", {})
    if not isinstance(cons, dict):
        raise TuneError(f"{where}: [constraints] must be a table")
    bad = sorted(set(cons) - CONSTRAINT_KEYS)
    if bad:
        raise TuneError(f"{where}: constraints: unknown key {bad[0]!r}; valid: {', '.join(sorted(CONSTRAINT_KEYS))}")
    tilt = cons.get("max_tilt_rad", MAX_TILT_RAD)
    if not _num(tilt) or tilt <= 0:
        raise TuneError(f"{where}: constraints.max_tilt_rad must be a positive number, got {tilt!r}")
    share = cons.get("max_saturated_share", MAX_SATURATED_SHARE)
    if not _num(share) or not 0 <= share <= 1:
        raise TuneError(f"{where}: constraints.max_saturated_share must be in [0, 1], got {share!r}")
    upper = cons.get("upper", {})
    if not isinstance(upper, dict):
        raise TuneError(f"{where}: constraints.upper must be a table metric = limit")
    for m, lim in upper.items():
        _metric(m, f"{where}: constraints.upper.{m}")
        if not _num(lim):
            raise TuneError(f"{where}: constraints.upper.{m} must be a finite number, got {lim!r}")

    # the space
    if "tune" in data:
        t = data["tune"]
        if not (isinstance(t, dict) and t and all(isinstance(v, dict) for v in t.values())):
            raise TuneError(f"{where}: [tune] must hold one table per parameter ([tune.NAME])")
        space = {}
        for name, p in t.items():
            w = f"{where}: tune.{name}"
            bad = sorted(set(p) - TUNE_KEYS)
            if bad:
                raise TuneError(f"{w}: unknown key {bad[0]!r}; valid: {', '.join(sorted(TUNE_KEYS))}")
            keys = p.get("keys")
            if not (isinstance(keys, list) and keys and all(isinstance(k, str) for k in keys)):
                raise TuneError(f"{w}.keys must be a non-empty list of parameters.<component>.<name>")
            for k in keys:
                if len(k.split(".")) != 3 or k.split(".")[0] != "parameters":
                    raise TuneError(f"{w}.keys: {k!r} must read parameters.<component>.<name>")
            lo, hi = p.get("low"), p.get("high")
            if not (_num(lo) and _num(hi)):
                raise TuneError(f"{w}: 'low' and 'high' must be finite numbers, got {lo!r}, {hi!r}")
            if not lo < hi:
                raise TuneError(f"{w}: bounds [{lo}, {hi}] are empty or inverted (need low < high)")
            log = p.get("log", False)
            if not isinstance(log, bool):
                raise TuneError(f"{w}.log must be true or false")
            if log and lo <= 0:
                raise TuneError(f"{w}: log bounds need low > 0, got low = {lo}")
            space[name] = Parameter(name, list(keys), float(lo), float(hi), log)
    else:
        space = default_space()

    fixed = {}
    st = data.get("set", {})
    if not isinstance(st, dict):
        raise TuneError(f"{where}: [set] must be a table of dotted keys")
    for k, v in st.items():
        parts = k.split(".")
        if not ((parts[0] == "parameters" and len(parts) == 3) or (parts[0] == "metrics" and len(parts) == 2)):
            raise TuneError(f"{where}: set.{k!r} must read parameters.<component>.<name> or metrics.<key>")
        fixed[k] = v
    if adapter.LAW_KEY in fixed:
        raise TuneError(f"{where}: set.{adapter.LAW_KEY!r}: give the law as 'law'")
    fixed[adapter.LAW_KEY] = law

    enq = data.get("enqueue", [])
    if not (isinstance(enq, list) and all(isinstance(e, dict) for e in enq)):
        raise TuneError(f"{where}: [[enqueue]] must be an array of tables name = value")
    for i, e in enumerate(enq):
        for n, v in e.items():
            if n not in space:
                raise TuneError(f"{where}: enqueue[{i}].{n}: not a tuned parameter ({', '.join(space)})")
            if not _num(v) or not space[n].low <= v <= space[n].high:
                raise TuneError(f"{where}: enqueue[{i}].{n} = {v!r} is outside [{space[n].low}, {space[n].high}]")
        missing = [n for n in space if n not in e]
        if missing:
            raise TuneError(f"{where}: enqueue[{i}] misses {missing[0]!r} (give every tuned parameter)")

    spec = Spec(path=path, name=path.stem, scenario=scenario, law=law, stop_time=stop,
                seeds=seeds, holdout_seeds=holdout, validation_scenarios=validation,
                trials=ints["trials"], batch=ints["batch"], sampler=sampler,
                sampler_seed=ints["sampler_seed"], startup_trials=ints["startup_trials"],
                population=ints["population"], robust_c=float(robust_c),
                failure_score=float(failure), start_from_baseline=start, fixed=fixed, space=space,
                enqueue=[{n: float(v) for n, v in e.items()} for e in enq], objectives=objectives,
                max_tilt_rad=float(tilt), max_saturated_share=float(share),
                upper={m: float(v) for m, v in upper.items()},
                description=str(data.get("description", "")), native=native, screen_inert=screen,
                normalise=normalise)
    if check_fmus:
        check_against_fmus(spec)
    return spec


def check_computable(spec: Spec, pool) -> None:
    """Every metric the score and the ``upper`` limits read is computed by a run of the base
    scenario (its own values, the first tuning seed, the spec's stop time): one that no run can
    give (e.g. a tracking error after a transient longer than the run) would make every candidate
    infeasible and burn the whole budget. TuneError naming the metric, before anything is written.
    A base run that fails checks nothing (making it run may be what the tuning is for)."""
    task = {"scenario": str(spec.scenario), "overrides": spec.overrides({}, spec.seeds[0]), "native": spec.native}
    res = adapter.evaluate(pool, [task], "check")[0]
    if res["status"] != "ok":
        return
    got = res["metrics"]
    for where, names in (("objective", [m for o in spec.objectives for m in o.terms]),
                         ("constraints.upper", list(spec.upper))):
        for m in names:
            v = got.get(m)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)):
                stop = spec.stop_time if spec.stop_time is not None else adapter.stop_time_of(spec.scenario, {})
                raise TuneError(f"{spec.path}: {where}: metric {m!r} cannot be computed from this scenario's runs "
                                f"(a run of {spec.scenario.name} with the base values, seed {spec.seeds[0]}, "
                                f"stop time {stop:g} s gives {v!r}); every candidate would be infeasible: "
                                f"choose another metric or change the runs (e.g. stop_time)")


def check_against_fmus(spec: Spec) -> None:
    """Expand the tuned patterns and check every key names a parameter of the scenario's FMUs;
    read the baseline (the base scenario's own value of each tuned parameter). Builds the
    missing FMUs of the base and validation scenarios (native ones with ``native``) here,
    before any cluster starts."""
    where = str(spec.path)
    base_over = adapter.nest({k: v for k, v in spec.fixed.items() if k != adapter.LAW_KEY})
    try:
        params = adapter.scenario_parameters(spec.scenario, base_over, spec.native)
    except adapter.ConfigurationError as e:
        raise TuneError(f"{where}: 'scenario' / [set]: {e}") from None
    for v in spec.validation_scenarios:
        try:
            adapter.ensure_fmus(v, base_over, spec.native)
        except adapter.ConfigurationError as e:
            raise TuneError(f"{where}: 'validation_scenarios': {v.name}: {e}") from None
    for k in spec.fixed:
        parts = k.split(".")
        if parts[0] == "parameters":
            if parts[1] not in params:
                raise TuneError(f"{where}: set.{k!r}: no component {parts[1]!r} "
                                f"(components: {', '.join(params)})")
            if parts[2] not in params[parts[1]]:
                raise TuneError(f"{where}: set.{k!r}: {parts[1]} has no parameter {parts[2]!r}")
    seen: dict[str, str] = {}
    for name, p in spec.space.items():
        keys = []
        for pat in p.patterns:
            _, comp, pname = pat.split(".")
            if comp not in params:
                raise TuneError(f"{where}: tune.{name}.keys: {pat!r}: no component {comp!r} "
                                f"(components: {', '.join(params)})")
            hits = [n for n in params[comp] if fnmatch.fnmatchcase(n, pname)]
            if not hits:
                raise TuneError(f"{where}: tune.{name}.keys: {pat!r}: {comp} has no such parameter")
            for h in hits:
                real = params[comp][h]
                if not isinstance(real, float):
                    raise TuneError(f"{where}: tune.{name}.keys: {comp}.{h} is not a Real parameter")
                k = f"parameters.{comp}.{h}"
                if k in seen:
                    raise TuneError(f"{where}: tune.{name}.keys: {k} is also tuned by {seen[k]!r}")
                if k in spec.fixed:
                    raise TuneError(f"{where}: tune.{name}.keys: {k} is also fixed in [set]")
                seen[k] = name
                keys.append(k)
        p.keys = keys
        values = {params[k.split(".")[1]][k.split(".")[2]] for k in keys}
        v = values.pop() if len(values) == 1 else None
        spec.baseline[name] = v if v is not None and p.low <= v <= p.high else None
    if (spec.normalise or spec.screen_inert) and any(v is None for v in spec.baseline.values()):
        missing = next(n for n, v in spec.baseline.items() if v is None)
        raise TuneError(f"{where}: {'objective.normalise' if spec.normalise else 'screen_inert'} needs the baseline, "
                        f"and tune.{missing} has none (its keys hold different values, or one outside its bounds)")


def with_law(spec: Spec, law: str) -> Spec:
    """The same spec for another law (the equal-budget comparison)."""
    out = copy.deepcopy(spec)
    out.law = law
    out.fixed[adapter.LAW_KEY] = law
    return out


def value_of(params: dict, spec: Spec) -> dict:
    """Tuned keys -> value of a candidate (the dotted overrides it sets)."""
    return {k: params[n] for n, p in spec.space.items() for k in p.keys}
