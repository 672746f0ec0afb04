"""manifest.json: what a run was made of, beside its metrics.json.

Enough to tell two result folders apart and to re-run one: the command line, the scenario and
SSD (with sha256), every component's FMU (path, sha256, GUID, model identifier, generation tool)
and the value of every parameter it was run with (the FMU's declared start value unless the
SSD, the scenario, ``--set`` or the seed set it), the versions of Python and of the packages the
engine uses, and the git commit of the source checkout when there is one. Units of the recorded
columns are in ``results.units.json`` (engine.formats).
"""
from __future__ import annotations

import hashlib
import platform
import subprocess
import sys
from pathlib import Path
from typing import Optional

from .results import write_json

PACKAGES = ("fmpy", "pythonfmu", "numpy", "scipy", "matplotlib", "lxml",
            "h5py", "dask", "libcosimpy")


_HASHES: dict = {}      # (path, mtime, size) -> sha256, per process (a sweep hashes each FMU once)
_ONCE: dict = {}        # package versions, git commit: once per process


def sha256(path: Path) -> str:
    st = Path(path).stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key not in _HASHES:
        _HASHES[key] = _sha256(path)
    return _HASHES[key]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def package_versions() -> dict:
    """Installed versions of the packages that make a run (None: not installed)."""
    if "packages" not in _ONCE:
        _ONCE["packages"] = _package_versions()
    return dict(_ONCE["packages"])


def _package_versions() -> dict:
    from importlib import metadata
    from .paths import distribution
    out = {"python": platform.python_version()}
    for name in (distribution(),) + PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_commit(where: Path) -> Optional[dict]:
    """{commit, dirty} of the git checkout holding ``where``; None outside one."""
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True,
                                text=True, timeout=5)
        if commit.returncode != 0:
            return None
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=where,
                                capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit.stdout.strip(), "dirty": bool(status.stdout.strip())}


def _start_value(desc, var):
    """A variable's declared start value in the type the scenario uses (Enumeration: item name)."""
    s = var.start
    if s is None:
        return None
    if var.type == "Real":
        return float(s)
    if var.type == "Integer":
        return int(s)
    if var.type == "Boolean":
        return s in (True, "true", "1", 1)
    if var.type == "Enumeration":
        by_value = {v: k for k, v in desc.enumeration_items(var).items()}
        return by_value.get(int(s), int(s))
    return s


def component_parameters(desc, given: dict) -> dict:
    """Every parameter of an FMU with the value the run used: given, else its start value."""
    out = {}
    for name, var in desc.vars.items():
        if var.causality in ("parameter", "structuralParameter") and var.variability in ("fixed", "tunable"):
            out[name] = given[name] if name in given else _start_value(desc, var)
    for name, value in given.items():    # inputs given a start value by the scenario
        out.setdefault(name, value)
    return dict(sorted(out.items()))


def build(resolved, argv: Optional[list[str]] = None, extra: Optional[dict] = None) -> dict:
    """The manifest of a resolved system (engine.scenario.ResolvedSystem)."""
    sc = resolved.scenario
    comps = {}
    for cfg in resolved.components:
        desc = resolved.descriptions[cfg.name]
        md = desc.md
        comps[cfg.name] = {
            "fmu": str(cfg.fmu), "sha256": sha256(Path(cfg.fmu)), "guid": desc.guid,
            "model_name": md.modelName, "model_identifier": desc.model_identifier,
            "fmi_version": md.fmiVersion, "generation_tool": md.generationTool,
            "parameters": component_parameters(desc, cfg.parameters),
        }
    files = {}
    for label, p in (("scenario", sc.path), ("ssd", sc.ssd_path)):
        if p is not None and Path(p).is_file():
            files[label] = {"path": str(p), "sha256": sha256(Path(p))}
    out = {
        "command": list(sys.argv if argv is None else argv),
        "scenario": sc.name, "files": files,
        "algorithm": sc.algorithm, "step": sc.step, "stop_time": sc.stop_time, "seed": sc.seed,
        "components": comps,
        "packages": package_versions(),
        "platform": {"system": platform.system(), "machine": platform.machine(),
                     "implementation": platform.python_implementation()},
        "git": _ONCE.setdefault("git", git_commit(Path(__file__).resolve().parent)),
    }
    if extra:
        out.update(extra)
    return out


def write(out_dir: Path, resolved, argv: Optional[list[str]] = None, extra: Optional[dict] = None) -> Path:
    path = Path(out_dir) / "manifest.json"
    write_json(path, build(resolved, argv, extra))
    return path


def other_scenario(out_dir: Path, scenario: Path) -> Optional[str]:
    """The input of a complete result in out_dir when it is not ``scenario`` (None otherwise):
    a complete result is never overwritten by a different scenario that shares its file name.
    The input is the file the user handed over: the scenario, or the .ssp or .fmu it was made
    for (metrics.json ``input``; ``scenario`` for results written before it existed)."""
    import json
    try:
        info = json.loads((Path(out_dir) / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(info, dict):
        return None
    owner = info.get("input") or info.get("scenario")
    if not info.get("complete") or not owner or Path(owner) == Path(scenario).resolve():
        return None
    return owner


def distinct_folder(base: Path, scenario: Path) -> Path:
    """``base`` or, when it holds another scenario's complete result, ``base-<hash of the path>``."""
    if other_scenario(base, scenario) is None:
        return base
    tag = hashlib.sha256(str(Path(scenario).resolve()).encode()).hexdigest()[:8]
    return base.with_name(f"{base.name}-{tag}")
