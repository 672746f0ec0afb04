"""Sweep files: a base scenario and what to vary, expanded into runs with stable ids.

The format is described in system/engine/sweep.py (which runs them).
"""
from __future__ import annotations

import hashlib
import itertools
import json
import random
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

from .errors import ConfigurationError
from .postprocess import Application, application
from .paths import check_path_text

SWEEP_KEYS = {"description", "scenario", "stop_time", "seeds", "set", "grid", "random"}
RUN_COLUMNS = ["steps", "wall_time_s", "realtime_factor"]


class SweepError(ValueError):
    """A sweep file that cannot be run; the message says what and where."""


@dataclass
class Run:
    run_id: str
    variant: str
    values: dict            # swept key -> value
    seed: Optional[int]
    overrides: dict         # nested overrides for load_scenario


@dataclass
class Sweep:
    path: Path
    name: str
    scenario: Path
    keys: list[str]
    runs: list[Run] = field(default_factory=list)
    description: str = ""
    app: Optional[Application] = None      # the base scenario's application (its metric columns)

    def metric_columns(self) -> list[str]:
        return list(self.app.sweep_columns if self.app else ()) + RUN_COLUMNS


# ----------------------------------------------------------------------------- the sweep file
def _nest(dotted: dict) -> dict:
    out: dict = {}
    for key, value in dotted.items():
        parts = key.split(".")
        d = out
        for p in parts[:-1]:
            d = d.setdefault(p, {})
            if not isinstance(d, dict):
                raise SweepError(f"key {key!r} conflicts with another key")
        d[parts[-1]] = value
    return out


def _check_key(key: str, where: str) -> None:
    from .scenario import TOP_KEYS
    top = key.split(".", 1)[0]
    if top not in TOP_KEYS or top in ("extends", "ssd", "components", "outputs", "description"):
        raise SweepError(f"{where}: {key!r} is not a scenario key that can be swept "
                         "(use parameters.<component>.<name>, seed, stop_time, algorithm, metrics.*)")
    if top == "parameters" and len(key.split(".")) != 3:
        raise SweepError(f"{where}: {key!r} must read parameters.<component>.<name>")


def _sample(spec, rng: random.Random, key: str, where: str):
    if isinstance(spec, dict):
        if set(spec) != {"choices"} or not isinstance(spec["choices"], list) or not spec["choices"]:
            raise SweepError(f"{where}: {key!r} must be [low, high] or {{ choices = [...] }}")
        return rng.choice(spec["choices"])
    if (isinstance(spec, list) and len(spec) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in spec)):
        lo, hi = spec
        if not lo <= hi:
            raise SweepError(f"{where}: {key!r} range [{lo}, {hi}] is empty")
        if isinstance(lo, int) and isinstance(hi, int):
            return rng.randint(lo, hi)
        return rng.uniform(float(lo), float(hi))
    raise SweepError(f"{where}: {key!r} must be [low, high] or {{ choices = [...] }}")


def run_id(scenario: Path, overrides: dict) -> str:
    """Hash of the resolved overrides of one run (and the base scenario file)."""
    text = json.dumps({"scenario": Path(scenario).resolve().as_posix(), "overrides": overrides},
                      sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _label(values: dict) -> str:
    if not values:
        return "base"
    return ", ".join(f"{k.rsplit('.', 1)[-1]}={v:.6g}" if isinstance(v, float) else
                     f"{k.rsplit('.', 1)[-1]}={v}" for k, v in values.items())


def _table(data: dict, key: str, path: Path) -> dict:
    v = data.get(key) or {}
    if not isinstance(v, dict):
        raise SweepError(f"{path}: [{key}] must be a table of dotted keys, got {v!r}")
    return v


def load_sweep(path: str | Path) -> Sweep:
    from .errors import ConfigurationError as _Bad
    try:
        check_path_text(path, "sweep file")
    except _Bad as e:
        raise SweepError(str(e)) from None
    path = Path(path).resolve()
    if not path.is_file():
        raise SweepError(f"{path}: sweep file not found")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise SweepError(f"{path}: malformed TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise SweepError(f"{path}: not UTF-8 text (byte {e.start}: {e.reason}); TOML files are UTF-8") from None
    except OSError as e:
        raise SweepError(f"{path}: cannot read: {e.strerror}") from None
    bad = set(data) - SWEEP_KEYS
    if bad:
        raise SweepError(f"{path}: unknown keys {sorted(bad)}; valid: {sorted(SWEEP_KEYS)}")
    if "scenario" not in data:
        raise SweepError(f"{path}: missing 'scenario' (path of the base scenario)")
    if not isinstance(data["scenario"], str) or not data["scenario"]:
        raise SweepError(f"{path}: 'scenario' must be the path of the base scenario, got {data['scenario']!r}")
    try:
        check_path_text(data["scenario"], f"{path}: 'scenario'")
    except _Bad as e:
        raise SweepError(str(e)) from None
    for key in ("set", "grid", "random"):
        _table(data, key, path)
    from .scenario import locate, shipped_hint
    scenario = locate(str(data["scenario"]), path.parent, "scenario")
    if not scenario.is_file():
        raise SweepError(f"{path}: base scenario {data['scenario']!r}: no such file {scenario} (paths are "
                         f"relative to the sweep file's folder{shipped_hint('scenario')})")
    if "grid" in data and "random" in data:
        raise SweepError(f"{path}: give either [grid] or [random], not both")
    seeds = data.get("seeds", [None])
    if not (isinstance(seeds, list) and seeds
            and all(s is None or (isinstance(s, int) and not isinstance(s, bool) and s >= 0) for s in seeds)):
        raise SweepError(f"{path}: 'seeds' must be a non-empty list of non-negative integers")
    fixed = dict(_table(data, "set", path))
    for k in fixed:
        _check_key(k, f"{path}: [set]")
    if "stop_time" in data:
        fixed["stop_time"] = data["stop_time"]
    variants: list[dict] = []
    keys: list[str] = []
    if "grid" in data:
        grid = data["grid"]
        for k, vals in grid.items():
            _check_key(k, f"{path}: [grid]")
            if not isinstance(vals, list) or not vals:
                raise SweepError(f"{path}: [grid] {k!r} must be a non-empty list of values")
        keys = list(grid)
        variants = [dict(zip(keys, combo)) for combo in itertools.product(*grid.values())]
    elif "random" in data:
        rnd = dict(data["random"])
        n = rnd.pop("samples", None)
        sampler_seed = rnd.pop("seed", 0)
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise SweepError(f"{path}: [random] needs samples = N (a positive integer)")
        if not isinstance(sampler_seed, int) or isinstance(sampler_seed, bool):
            raise SweepError(f"{path}: [random] seed must be an integer")
        for k in rnd:
            _check_key(k, f"{path}: [random]")
        keys = list(rnd)
        rng = random.Random(sampler_seed)
        variants = [{k: _sample(rnd[k], rng, k, f"{path}: [random]") for k in keys} for _ in range(n)]
    else:
        variants = [{}]
    if "seed" in keys and seeds != [None]:
        raise SweepError(f"{path}: 'seed' is swept; drop 'seeds' (or sweep something else)")
    from .scenario import load_scenario
    try:
        base = load_scenario(scenario)
        app = application(base.application, str(scenario))
    except ConfigurationError as e:
        raise SweepError(f"{path}: base scenario: {e}") from None
    sw = Sweep(path=path, name=path.stem, scenario=scenario, keys=keys,
               description=str(data.get("description", "")), app=app)
    seen = set()
    checked = set()
    for values in variants:
        variant = dict(fixed)
        variant.update(values)
        try:
            nested = _nest(variant)
        except SweepError as e:
            raise SweepError(f"{path}: {e}") from None
        key = json.dumps(nested, sort_keys=True, default=repr)
        if key not in checked:   # every value's type and range, as the scenario takes it, before any run
            checked.add(key)
            try:
                load_scenario(scenario, nested)
            except ConfigurationError as e:
                raise SweepError(f"{path}: variant {_label(values)}: {e}") from None
        for seed in seeds:
            dotted = dict(fixed)
            dotted.update(values)
            if seed is not None:
                dotted["seed"] = seed
            overrides = _nest(dotted)
            overrides["plots"] = False
            rid = run_id(scenario, overrides)
            if rid in seen:   # e.g. a grid listing a value twice: one run
                continue
            seen.add(rid)
            sw.runs.append(Run(rid, _label(values), values, dotted.get("seed"), overrides))
    return sw
