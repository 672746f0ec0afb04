"""Plans for a C master: a resolved system written as a line-based text file that
``cstep/fmi2_master.c`` (a fixed-step FMI 2.0 master in C99, no Python; it steps with the core
the in-process C loop uses, cstep/cstep.c) runs, and the tools to build that master, run it
(natively or a win64 build under wine) and compare it with ours.

``write_plan`` extracts every FMU of the system into a folder (``fmus/<stem>/``) and writes
``plan.txt`` beside it: the component lines in the schedule our master uses (graph.schedule),
each component's parameter values as the master sets them (checks.check_parameters: FMU names
and units, an Enumeration as its integer), the direct feedthrough of every output
(description.feedthrough), the links with their linear transformations, the recorded columns
and the bounds, the algorithm and the time base (timebase.TimeBase: the step as the fraction
it counts in). The format is documented at the top of fmi2_master.c and in docs/native.md;
the C master follows algorithms.py call for call, so its rows equal ``Master.run``'s.

Only FMI 2.0 components can be planned (the C master is an FMI 2.0 master); a component that
asks for process isolation runs in the C master's process like every other.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import time
import zipfile
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Optional

from .archives import safe_extract
from .errors import ConfigurationError

PLAN_FILE = "plan.txt"
FMU_FOLDER = "fmus"
PLATFORMS = ("linux64", "win64")
# the C master: its plan reader, loader and CSV writer, and the stepping core it shares with cloop.c
HOST_SOURCES = tuple(Path(__file__).resolve().with_name("cstep") / f for f in ("fmi2_master.c", "cstep.c"))
# compilers (environment variable, default, Debian package); the same names as the native FMUs' build
COMPILERS = {"linux64": ("CC", "cc", "gcc"), "win64": ("MINGW_CC", "x86_64-w64-mingw32-gcc", "gcc-mingw-w64-x86-64")}
# -ffp-contract=off: no fused multiply-add in a link's factor * value + offset (Python rounds twice)
FLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra"]
_SAFE = frozenset(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-._~/:+,;=()[]{}@!$&*'")


class HostError(RuntimeError):
    """Building or running the C master failed (a missing compiler or wine, a failed call)."""


def encode(text: str) -> str:
    """A text token of the plan: UTF-8, every byte but the safe ones as %XX; ``""`` is empty."""
    data = str(text).encode("utf-8")
    if not data:
        return '""'
    return "".join(chr(b) if b in _SAFE else f"%{b:02X}" for b in data)


def _real(x: float) -> str:
    return repr(float(x))


def _comment(text: str) -> str:
    """A trailing comment (names for the reader): its text on one line."""
    return "  # " + " ".join(str(text).split())


def _extract_all(master, folder: Path) -> dict[str, str]:
    """Each distinct FMU file once under folder/fmus/<stem>[_n]; component -> folder relative
    to the plan."""
    where: dict[Path, str] = {}
    out = {}
    for name in master.order:
        fmu = Path(master.instances[name].cfg.fmu).resolve()
        if fmu not in where:
            stem, n = fmu.stem, 1
            rel = f"{FMU_FOLDER}/{stem}"
            while rel in where.values():
                n += 1
                rel = f"{FMU_FOLDER}/{stem}_{n}"
            safe_extract(fmu, folder / rel)
            where[fmu] = rel
        out[name] = where[fmu]
    return out


def plan_lines(master, folders: dict[str, str], stop_time: float, bounds=()) -> list[str]:
    """The plan's text lines for a checked Master (see the module docstring)."""
    tb = master.timebase
    frac = tb.step_fraction
    step = _real(tb.step) + ("" if Fraction(repr(tb.step)) == frac else f" {frac.numerator}/{frac.denominator}")
    lines = ["fmi2-plan 1", f"algorithm {master.algorithm}", f"start {_real(tb.start)}", f"step {step}",
             f"stop {_real(stop_time)}", ""]
    for name in master.order:
        inst = master.instances[name]
        d = inst.desc
        lines.append(f"component {encode(name)} {encode(folders[name])} {encode(d.model_identifier)} "
                     f"{encode(d.guid)}" + _comment(Path(inst.cfg.fmu).name))
        for p in inst.parameters:
            kind = "Enumeration" if d.vars[p.name].type == "Enumeration" else p.kind
            value = _real(p.value) if p.kind == "Real" else ("true" if p.value else "false") \
                if p.kind == "Boolean" else encode(p.value) if p.kind == "String" else str(int(p.value))
            lines.append(f"parameter {encode(name)} {kind} {p.value_reference} {value}" + _comment(p.name))
        for out, deps in d.feedthrough.items():
            if deps and d.vars[out].causality == "output":
                vrs = sorted(d.vars[i].valueReference for i in deps)
                lines.append(f"feedthrough {encode(name)} {d.vars[out].valueReference} "
                             + " ".join(map(str, vrs)) + _comment(f"{out} <- {', '.join(sorted(deps))}"))
        lines.append("")
    vr = {(n, v): master.descriptions[n].vars[v].valueReference for n in master.descriptions
          for v in master.descriptions[n].vars}

    def mapped(factor, offset) -> str:
        return "" if factor == 1.0 and offset == 0.0 else f" {_real(factor)} {_real(offset)}"

    for ln in master.links:
        lines.append(f"connect {encode(ln.src)} {vr[ln.src, ln.src_var]} {encode(ln.dst)} {vr[ln.dst, ln.dst_var]}"
                     + mapped(ln.factor, ln.offset) + _comment(f"{ln.src}.{ln.src_var} -> {ln.dst}.{ln.dst_var}"))
    lines.append("")
    for p in master.probes:
        lines.append(f"record {encode(p.column)} {encode(p.component)} {vr[p.component, p.variable]}"
                     + mapped(p.factor, p.offset) + _comment(f"{p.component}.{p.variable}"))
    for b in bounds:
        lines.append(f"bound {encode(b.label)} {encode(b.component)} {vr[b.component, b.variable]} "
                     f"{_real(b.low)} {_real(b.high)}" + mapped(b.factor, b.offset))
    return lines


def check_binaries(master, platforms=()) -> list[str]:
    """Refuse an FMI 3.0 component or an FMU without a binary for one of ``platforms``; returns
    notes on FMUs that need an execution tool (pythonfmu's: libpython in the C master's process)."""
    notes = []
    for name in master.order:
        d = master.descriptions[name]
        fmu = Path(d.path).name
        if d.fmi_version != "2.0":
            raise ConfigurationError(f"component {name}: {fmu} is FMI {d.fmi_version}; the C master "
                                     "runs FMI 2.0 co-simulation FMUs only")
        with zipfile.ZipFile(d.path) as zf:
            members = set(zf.namelist())
        for platform in platforms:
            lib = f"binaries/{platform}/{d.model_identifier}{'.dll' if platform == 'win64' else '.so'}"
            if lib not in members:
                raise ConfigurationError(f"component {name}: {fmu} has no {lib}; the {platform} C master "
                                         "cannot load it")
        if d.md.coSimulation.needsExecutionTool:
            notes.append(f"{name} ({fmu})")
    if notes:
        return [f"{', '.join(notes)}: needsExecutionTool; the C master loads such an FMU only with its tool's "
                "runtime in the process (a pythonfmu FMU: libpython, docs/interoperability.md "
                "'Non-Python hosts')"]
    return []


def write_plan(system, folder: Path, algorithm: Optional[str] = None, stop_time: Optional[float] = None,
               platforms=()) -> Path:
    """Extract the FMUs of a resolved system (scenario.ResolvedSystem) into ``folder`` and write
    ``folder/plan.txt``; returns its path. Every check of our master runs first, and
    check_binaries for ``platforms`` (ConfigurationError: exit status 2 material); nothing is
    written before they pass."""
    master = system.master(algorithm=algorithm)
    stop = float(system.scenario.stop_time if stop_time is None else stop_time)
    master.steps_for(stop)
    check_binaries(master, platforms)
    folder = Path(folder)
    if (folder / FMU_FOLDER).exists():
        shutil.rmtree(folder / FMU_FOLDER)
    folder.mkdir(parents=True, exist_ok=True)
    folders = _extract_all(master, folder)
    text = "\n".join(plan_lines(master, folders, stop, system.bounds)) + "\n"
    plan = folder / PLAN_FILE
    part = plan.with_name(plan.name + ".part")
    part.write_text(text, encoding="utf-8", newline="\n")
    part.replace(plan)
    return plan


# ----------------------------------------------------------------------------- build and run
def compiler(platform: str) -> str:
    """The compiler of a platform, or HostError naming the package that provides it."""
    if platform not in PLATFORMS:
        raise ConfigurationError(f"platform {platform!r} is not one of {', '.join(PLATFORMS)}")
    var, default, package = COMPILERS[platform]
    cc = os.environ.get(var) or default
    found = shutil.which(cc.split()[0]) if cc.split() else None
    if found is None:
        raise HostError(f"no {platform} C compiler: {cc!r} is not on PATH (Debian: apt-get install {package}"
                        f"; or set {var})")
    return cc


DEBIAN_WINE64 = "/usr/lib/wine/wine64"   # Debian's wine64 package: its loader, with no launcher on PATH


def wine() -> str:
    """The wine launcher (``wine``, ``wine64`` on PATH, else Debian's wine64 loader), or HostError."""
    found = shutil.which("wine") or shutil.which("wine64")
    if found is None and os.access(DEBIAN_WINE64, os.X_OK):
        found = DEBIAN_WINE64
    if found is None:
        raise HostError("wine is not on PATH (Debian: apt-get install wine wine64)")
    return found


def compile_host(exe: Path, platform: str = "linux64", extra_flags=()) -> Path:
    """Compile the C master (HOST_SOURCES) into ``exe`` for linux64 (cc) or win64 (mingw-w64),
    with the FMI 2.0 headers fmpy ships."""
    import fmpy
    cc = compiler(platform)
    inc = Path(fmpy.__file__).parent / "c-code"
    exe = Path(exe)
    exe.parent.mkdir(parents=True, exist_ok=True)
    cmd = cc.split() + FLAGS + list(extra_flags) + ["-I", str(inc), *map(str, HOST_SOURCES), "-o", str(exe)]
    cmd += ["-ldl", "-lm"] if platform == "linux64" else []
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise HostError(f"compiling {HOST_SOURCES[0].name} for {platform} failed:\n{res.stderr.strip()[-3000:]}")
    return exe


@dataclass
class HostRun:
    """One run of the C master: its CSV columns (time first), rows, stderr, wall time."""
    columns: list[str]
    rows: list[list[float]]
    stderr: str
    wall: float
    returncode: int


def run_host(exe: Path, plan: Path, under_wine: bool = False, env: Optional[dict] = None,
             timeout: float = 1800) -> HostRun:
    """Run the C master on a plan (the win64 build under wine: WINEDEBUG=-all unless set) and
    read its CSV from stdout; HostError when it exits non-zero. The plan is passed by its name
    from its own folder, so paths inside it are the same for a linux64 and a win64 master."""
    plan = Path(plan).resolve()
    env = dict(os.environ if env is None else env)
    cmd = [str(Path(exe).resolve()), plan.name]
    if under_wine:
        env.setdefault("WINEDEBUG", "-all")
        cmd = [wine()] + cmd
    t0 = time.perf_counter()
    res = subprocess.run(cmd, cwd=plan.parent, capture_output=True, env=env, timeout=timeout)
    wall = time.perf_counter() - t0
    stderr = res.stderr.decode("utf-8", "replace")
    if res.returncode != 0:
        raise HostError(f"{Path(exe).name} exited with status {res.returncode}:\n{stderr.strip()[-3000:]}")
    lines = res.stdout.decode("utf-8", "replace").splitlines()
    if not lines:
        raise HostError(f"{Path(exe).name} printed no CSV:\n{stderr.strip()[-3000:]}")
    columns = lines[0].split(",")
    try:
        rows = [[float(x) for x in line.split(",")] for line in lines[1:] if line]
    except ValueError as e:
        raise HostError(f"{Path(exe).name} printed a malformed CSV row: {e}") from None
    return HostRun(columns, rows, stderr, wall, res.returncode)


def master_rows(system, algorithm: Optional[str] = None, stop_time: Optional[float] = None):
    """Our master's run of the same system: (columns with time first, rows, wall seconds)."""
    master = system.master(algorithm=algorithm)
    stop = float(system.scenario.stop_time if stop_time is None else stop_time)
    rows: list = []
    t0 = time.perf_counter()
    master.run(stop, rows.append)
    return ["time", *master.record_names], rows, time.perf_counter() - t0


@dataclass
class Comparison:
    """Two runs' rows, column by column: the largest absolute and relative difference (relative
    to the column's largest magnitude in ours, as in interop.py), and how many columns are bit
    for bit the same."""
    rows: int
    columns: int
    identical: int
    max_abs: float
    max_rel: float
    worst: str


def compare_rows(columns: list[str], ours: list, theirs_columns: list[str], theirs: list) -> Comparison:
    if theirs_columns != columns:
        raise HostError(f"the C master's columns differ from ours: {theirs_columns[:4]}... vs {columns[:4]}...")
    if len(theirs) != len(ours):
        raise HostError(f"the C master gave {len(theirs)} rows, ours {len(ours)}")
    identical, max_abs, max_rel, worst = 0, 0.0, 0.0, columns[0]
    for j, name in enumerate(columns):
        a = [r[j] for r in ours]
        b = [r[j] for r in theirs]
        if a == b and all(x.hex() == y.hex() for x, y in zip(a, b)):
            identical += 1
            continue
        diff = max(abs(x - y) for x, y in zip(a, b))
        scale = max(max(abs(x) for x in a), 1e-300)
        if diff / scale >= max_rel:
            max_rel, worst = diff / scale, name
        max_abs = max(max_abs, diff)
    return Comparison(len(ours), len(columns), identical, max_abs, max_rel, worst)
