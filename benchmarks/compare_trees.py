"""Compare two checkouts of the project: bit-identical results and master speed.

    python benchmarks/compare_trees.py BEFORE_DIR [AFTER_DIR] [--scenario S] [--repeat N]

For each algorithm (Gauss-Seidel, Jacobi), runs ``system/run.py`` on the scenario in both trees
(each tree builds its own FMUs from its own sources into its build/ folder) and compares the two
results.csv byte for byte; then times the master's stepping loop (null sink, 20 s) in fresh
processes, alternating the trees, and reports the median µs per step of each.
Used to check that a hot-path change keeps results bit-identical (docs/performance.md).
Each tree runs in its own interpreter, ``TREE/.venv/bin/python`` (``python3 make.py setup`` in
that tree): the code imports itself as ``quadrotor_cosim.…``, which a tree's editable install
maps to that tree, so another interpreter would run its own checkout instead.

    python benchmarks/compare_trees.py BEFORE_DIR --same-fmus [--stop-time T] [--repeat N]

times only the two masters (process CPU time, less disturbed by other processes than wall
time) on the *same* FMU files: the after tree resolves the scenario (FMUs
of its build/ folder, parameters as FMI values, links, recorded outputs) into a JSON file that
both trees' masters load; so a difference is the master's, not the FMUs'. Results of both are
compared bit for bit as well.
"""
from __future__ import annotations

import argparse
import filecmp
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# run by the tree's interpreter in the tree (a tree from before the code named itself
# quadrotor_cosim.… finds its bare `system` package there: `python -c` puts the working folder first)
_TIME = r"""
import sys, time
try:
    from quadrotor_cosim.system.project import load_scenario, resolve
    sc = load_scenario(sys.argv[1], {"stop_time": 20.0})
    m = resolve(sc).master(algorithm=sys.argv[2])
except ImportError:   # a tree from before system/engine (issue 12)
    from system.scenario import load_scenario, build_system
    from system.master import Master
    sc = load_scenario(sys.argv[1], {"stop_time": 20.0})
    m = Master(*build_system(sc), step=sc.step, algorithm=sys.argv[2], record=sc.outputs, bounds=sc.bounds)
n = m.steps_for(20.0)
marks = []
t_first, t_last = m.time_at(0), m.time_at(n)
def sink(row):
    if row[0] == t_first or row[0] == t_last:
        marks.append(time.perf_counter())
m.run(20.0, sink)
print((marks[-1] - marks[0]) / n * 1e6)
"""


_DUMP = r"""
import json, sys
from quadrotor_cosim.system.engine.checks import check_parameters
from quadrotor_cosim.system.project import load_scenario, resolve
r = resolve(load_scenario(sys.argv[1]))
print(json.dumps({
    "step": r.scenario.step,
    "components": [{"name": c.name, "fmu": str(c.fmu),
                    "parameters": {p.name: p.value for p in check_parameters(r.descriptions[c.name], c)}}
                   for c in r.components],
    "links": [[l.src, l.src_var, l.dst, l.dst_var, l.factor, l.offset] for l in r.links]}))
"""

_TIME_SAME = r"""
import hashlib, json, sys, time
try:
    from quadrotor_cosim.system.engine import ComponentConfig, Link, Master
except ImportError:   # a tree from before system/engine (issue 12)
    from system.master import ComponentConfig, Link, Master
spec = json.load(open(sys.argv[1]))
stop = float(sys.argv[3])
comps = [ComponentConfig(c["name"], c["fmu"], c["parameters"]) for c in spec["components"]]
links = [Link(*l, label=f"{l[0]}.{l[1]} -> {l[2]}.{l[3]}") for l in spec["links"]]
m = Master(comps, links, step=spec["step"], algorithm=sys.argv[2])
n = m.steps_for(stop)
marks, h = [], hashlib.sha256()
t_first, t_last = m.time_at(0), m.time_at(n)
def sink(row):
    h.update(repr(row).encode())
    if row[0] == t_first or row[0] == t_last:
        marks.append(time.process_time())
m.run(stop, sink)
print((marks[-1] - marks[0]) / n * 1e6, h.hexdigest())
"""


def python_of(tree: Path) -> Path:
    """The tree's own interpreter (its .venv), in which ``quadrotor_cosim`` is that tree's code."""
    for exe in (tree / ".venv" / "bin" / "python", tree / ".venv" / "Scripts" / "python.exe"):
        if exe.is_file():
            return exe
    return tree / ".venv" / "bin" / "python"


def same_fmus(trees: dict, scenario: str, stop: float, repeat: int) -> int:
    """Both masters on the after tree's FMUs (see the module docstring)."""
    after = trees["after"]
    res = subprocess.run([python_of(after), "-c", _DUMP, str(after / scenario)], cwd=after,
                         capture_output=True, text=True)
    if res.returncode != 0:
        print(f"resolving the scenario failed\n{res.stderr[-2000:]}")
        return 2
    ok = True
    with tempfile.TemporaryDirectory(prefix="qcosim_cmp_") as tmp:
        spec = Path(tmp) / "system.json"
        spec.write_text(res.stdout.strip().splitlines()[-1])
        for alg in ("gauss-seidel", "jacobi"):
            t = {k: [] for k in trees}
            digest = {}
            for _ in range(repeat):
                for label, tree in trees.items():
                    r = subprocess.run([python_of(tree), "-c", _TIME_SAME, str(spec), alg, repr(stop)],
                                       cwd=tree, capture_output=True, text=True)
                    if r.returncode != 0:
                        print(f"{label} {alg}: timing failed\n{r.stderr[-2000:]}")
                        return 2
                    us, dig = r.stdout.strip().splitlines()[-1].split()
                    t[label].append(float(us))
                    digest.setdefault(label, set()).add(dig)
            same = digest["before"] == digest["after"] and len(digest["after"]) == 1
            ok &= same
            b, a = statistics.median(t["before"]), statistics.median(t["after"])
            print(f"{alg}: rows {'bit-identical' if same else 'DIFFERENT'}; master loop {b:.1f} -> {a:.1f} "
                  f"CPU µs/step (median of {repeat}, same FMUs, null sink, {stop:g} s; before "
                  f"{', '.join(f'{x:.1f}' for x in t['before'])}; after {', '.join(f'{x:.1f}' for x in t['after'])})")
    return 0 if ok else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python benchmarks/compare_trees.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("before")
    ap.add_argument("after", nargs="?", default=str(ROOT))
    ap.add_argument("--scenario", default="scenarios/default.toml", help="path inside each tree")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--same-fmus", action="store_true", help="time both masters on the after tree's FMUs only")
    ap.add_argument("--stop-time", type=float, default=20.0, help="simulated seconds per timing (--same-fmus)")
    args = ap.parse_args(argv)
    trees = {"before": Path(args.before).resolve(), "after": Path(args.after).resolve()}
    for tree in trees.values():
        if not python_of(tree).is_file():
            print(f"{tree}: no .venv with the project installed from it (python3 make.py setup there)")
            return 2
    if args.same_fmus:
        print(f"load average before: {os.getloadavg()[0]:.2f}")
        code = same_fmus(trees, args.scenario, args.stop_time, args.repeat)
        print(f"load average after: {os.getloadavg()[0]:.2f}")
        return code
    ok = True
    with tempfile.TemporaryDirectory(prefix="qcosim_cmp_") as tmp:
        for alg in ("gauss-seidel", "jacobi"):
            outs = {}
            for label, tree in trees.items():
                out = Path(tmp) / f"{label}_{alg}"
                res = subprocess.run([python_of(tree), str(tree / "system" / "run.py"),
                                      str(tree / args.scenario), "--out", str(out), "--no-plots",
                                      "--algorithm", alg], cwd=tree, capture_output=True, text=True)
                if res.returncode != 0:
                    print(f"{label} {alg}: run failed\n{res.stderr[-2000:]}")
                    return 2
                outs[label] = out / "results.csv"
            same = filecmp.cmp(outs["before"], outs["after"], shallow=False)
            lines = sum(1 for _ in open(outs["after"]))
            print(f"{alg}: results.csv {'bit-identical' if same else 'DIFFERENT'} ({lines} lines)")
            ok &= same
    for alg in ("gauss-seidel", "jacobi"):
        t = {k: [] for k in trees}
        for _ in range(args.repeat):
            for label, tree in trees.items():
                res = subprocess.run([python_of(tree), "-c", _TIME, str(tree / args.scenario), alg],
                                     cwd=tree, capture_output=True, text=True)
                if res.returncode != 0:
                    print(f"{label} {alg}: timing failed\n{res.stderr[-2000:]}")
                    return 2
                t[label].append(float(res.stdout.strip().splitlines()[-1]))
        b, a = statistics.median(t["before"]), statistics.median(t["after"])
        print(f"{alg}: master loop {b:.1f} -> {a:.1f} µs/step (median of {args.repeat}, null sink, "
              f"20 s), {b / a:.2f}x")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
