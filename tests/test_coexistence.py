"""Our Python FMUs coexist in one plain fmpy process (issue 13 item 7).

Each FMU packs its code as a package unique to it (``qcosim_<model>_<digest>``, system/build.py),
so in one interpreter

* every ordered pair A, B runs: ``fmpy.simulate_fmu(A)`` then ``simulate_fmu(B)`` (fmpy extracts
  each run into a fresh folder and deletes it afterwards), and all of them run one after another;
* a host's own ``components`` package neither breaks them nor is replaced by ours;
* an invalid parameter (Real below its minimum, Enumeration value out of range) is logged with
  status error naming the parameter, and the setter (Enumeration) or fmi2ExitInitializationMode
  (Real range, checked when the model is built) returns fmi2Error, so fmpy records no row
  (our FMI layer, components/pyfmu: a logged error is the call's status);
* the interpreter exits normally afterwards (no exit-time abort, no os._exit).

Each first FMU A gets a fresh subprocess that runs A, then every other FMU, then A again from a
new extraction (its first folder is gone by then): every ordered pair is covered with A first in
a clean interpreter. Subprocesses, because a failing FMU may take its process down.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from quadrotor_cosim.system.build.declarations import discover
from quadrotor_cosim.system.build.library import ensure_built

pytestmark = pytest.mark.fmu

ROOT = Path(__file__).resolve().parents[1]

# run in a subprocess: argv = JSON {"fmus": [paths], "host": folder or null, "bad": [...]}
DRIVER = textwrap.dedent(r'''
    import importlib.abc, json, math, sys
    job = json.loads(sys.argv[1])
    if job["host"]:
        sys.path.insert(0, job["host"])
        import components as host_components
    else:
        class NoProjectComponents(importlib.abc.MetaPathFinder):
            """Our FMUs must not fall back on the working tree's ``components``."""
            def find_spec(self, name, path=None, target=None):
                if name == "components" or name.startswith("components."):
                    raise ImportError("the project's components package is not available here")
                return None
        sys.meta_path.insert(0, NoProjectComponents())
    import fmpy
    out = {"runs": [], "bad": []}
    for fmu in job["fmus"]:
        try:
            res = fmpy.simulate_fmu(fmu, stop_time=0.05, output_interval=0.01, validate=False)
            values = [float(x) for row in res for x in list(row)[1:]]
            out["runs"].append([fmu, len(res), sum(not math.isfinite(v) for v in values), None])
        except Exception as e:
            out["runs"].append([fmu, 0, 0, f"{type(e).__name__}: {e}"])
    for fmu, name, value in job["bad"]:
        log = []
        def logger(*args):
            log.append(" ".join(a.decode("utf-8", "replace") if isinstance(a, bytes) else str(a)
                                for a in args))
        try:
            res = fmpy.simulate_fmu(fmu, stop_time=0.05, output_interval=0.01, validate=False,
                                    start_values={name: value}, logger=logger, debug_logging=True)
            error, rows = None, len(res)
            nans = sum(not math.isfinite(float(x)) for row in res for x in list(row)[1:])
        except Exception as e:
            error, rows, nans = f"{type(e).__name__}: {e}", 0, 0
        out["bad"].append([fmu, name, value, error, rows, nans, log])
    if job["host"]:
        out["host_marker"] = getattr(sys.modules["components"], "MARKER", None)
        out["host_same"] = sys.modules["components"] is host_components
    out["foreign"] = sorted(m for m in sys.modules
                            if (m == "components" or m.startswith("components.")) and
                            not (job["host"] and m == "components"))
    print("RESULT " + json.dumps(out))
    sys.stdout.flush()
    # a normal exit: interpreter finalisation with our FMI layer loaded must not abort
''')


@pytest.fixture(scope="module")
def python_fmus() -> dict[str, str]:
    names = sorted(n for n, s in discover().items() if not s.native)
    return {n: str(p) for n, p in ensure_built(names).items()}


def _drive(job: dict, timeout: float = 300) -> dict:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    res = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(job)], capture_output=True,
                         text=True, timeout=timeout, cwd=job.get("cwd") or os.getcwd(), env=env)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("RESULT ")]
    assert res.returncode == 0 and lines, f"driver failed ({res.returncode}):\n{res.stdout}\n{res.stderr[-3000:]}"
    return json.loads(lines[-1][len("RESULT "):])


def _check_runs(out: dict, first: str) -> None:
    assert len(out["runs"]) > 1
    for fmu, rows, nans, error in out["runs"]:
        assert error is None, f"after {Path(first).name}: {Path(fmu).name} failed: {error}"
        assert rows == 6 and nans == 0, (Path(fmu).name, rows, nans)
    assert out["foreign"] == [], f"modules named components.* were imported: {out['foreign']}"


@pytest.mark.slow
def test_every_ordered_pair_runs_in_one_fmpy_process(python_fmus, tmp_path):
    paths = list(python_fmus.values())
    assert len(paths) >= 7
    for a in paths:
        order = [a] + [b for b in paths if b != a] + [a]
        _check_runs(_drive({"fmus": order, "host": None, "bad": [], "cwd": str(tmp_path)}), a)


def test_a_host_components_package_is_neither_broken_nor_replaced(python_fmus, tmp_path):
    host = tmp_path / "host"
    (host / "components").mkdir(parents=True)
    (host / "components" / "__init__.py").write_text('MARKER = "host"\n')
    (host / "components" / "common.py").write_text('raise ImportError("the host\'s own module")\n')
    out = _drive({"fmus": list(python_fmus.values()), "host": str(host), "bad": [],
                  "cwd": str(tmp_path)})
    _check_runs(out, "host")
    assert out["host_marker"] == "host" and out["host_same"] is True


INVALID = [("m", -1.0, "'m'"),        # Real below its declared minimum
           ("model", 7, "'model'")]   # Enumeration: no item 7 (items 1..2)


@pytest.mark.parametrize("name, value, expected, call", [
    (*INVALID[0], "fmi2ExitInitializationMode"),   # the range is checked when the model is built
    (*INVALID[1], "fmi2SetInteger")])              # an Enumeration item is checked when set
def test_an_invalid_parameter_is_an_error_status_and_fmpy_records_no_row(python_fmus, tmp_path,
                                                                         name, value, expected, call):
    """The error is logged with status error (3) naming the parameter, the call returns
    fmi2Error, fmpy raises and records no row: no NaN row, no fmi2OK."""
    out = _drive({"fmus": [], "host": None, "bad": [[python_fmus["Quadrotor"], name, value]],
                  "cwd": str(tmp_path)})
    fmu, _, _, error, rows, nans, log = out["bad"][0]
    errors = [line for line in log if " 3 " in line and expected in line]
    assert errors, (error, log)
    assert error is not None and f"{call} failed with status 3" in error, (error, log)
    assert rows == 0 and nans == 0


def test_each_fmu_packs_one_package_of_its_own(python_fmus):
    import zipfile

    from quadrotor_cosim.system.build.python_fmu import packed_package
    sources = discover()
    tops = {}
    for name, path in python_fmus.items():
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            top = {n.split("/")[1] for n in names if n.startswith("resources/") and n.count("/") >= 2
                   and n.split("/")[1] not in ("pythonfmu", "__pycache__")}   # the entry script's bytecode
            assert top == {packed_package(sources[name])}, (name, top)
            code = "".join(zf.read(n).decode() for n in names
                           if n.startswith("resources/") and n.endswith(".py")
                           and not n.startswith("resources/pythonfmu/"))
        assert "import components" not in code and "from components" not in code, name
        tops[name] = top.pop()
    assert len(set(tops.values())) == len(tops)
