"""Our FMI 2.0 layer of the Python FMUs (components/pyfmu/pyfmu.c, docs/python_fmus.md).

* every Python FMU runs through fmpy extracted under folders with spaces, non-ASCII characters,
  '%' and '#' (the resource URI is percent-decoded; pythonfmu 0.7.0's layer segfaulted), with
  the same numbers as from a plain folder; each odd folder in a fresh process, so the FMU's
  module is imported from that folder;
* an exception raised in a third-party slave's Python (FxRawHostile: pythonfmu's own build, no
  project guard, our layer put in by ``hostile.with_our_layer``) is fmi2Error with its
  text in the FMI log; the instance stays usable and is freed once, the process exits cleanly;
* fmi2GetFMUstate overwrites a state passed back in place; serialise/deserialise round trip;
* without a C compiler the build keeps pythonfmu's binary with a one-line note;
* the FMU's content hash covers the layer's source.

Driven in subprocesses: a fault in a C layer must not take pytest down.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from hostile import build_raw_pythonfmu, with_our_layer
from quadrotor_cosim.system.build import python_fmu
from quadrotor_cosim.system.build.declarations import discover
from quadrotor_cosim.system.build.library import ensure_built

ROOT = Path(__file__).resolve().parents[1]
# the same folder names as the native FMUs' test (tests/test_native_fmi.py)
ODD_NAMES = ["with space", "n\u00e4tive \u00fc\u00df \u6f22\u5b57", "100%", "a#b", "mix %20 # %zz \u00e9"]

pytestmark = [pytest.mark.fmu,
              pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None,
                                 reason="no C compiler: the Python FMUs carry pythonfmu's binary")]


def _run(script: str, *args, timeout: float = 300) -> dict:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    res = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True,
                         timeout=timeout, cwd=str(ROOT), env=env)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("RESULT ")]
    assert res.returncode == 0 and lines, f"rc {res.returncode}\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return json.loads(lines[-1][len("RESULT "):])


@pytest.fixture(scope="module")
def python_fmus() -> dict[str, Path]:
    names = sorted(n for n, s in discover().items() if not s.native)
    return ensure_built(names)


@pytest.fixture(scope="module")
def raw_fmu(tmp_path_factory) -> Path:
    return with_our_layer(build_raw_pythonfmu(tmp_path_factory.mktemp("raw")), "FxRawHostile")


ODD_PATH_DRIVER = textwrap.dedent(r'''
    import json, sys, zipfile
    from pathlib import Path
    import fmpy
    job = json.loads(sys.argv[1])
    out = {}
    for fmu in job["fmus"]:
        unzip = Path(job["folder"]) / Path(fmu).stem
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(unzip)
        log = []
        def logger(*a):
            log.append(" ".join(x.decode("utf-8", "replace") if isinstance(x, bytes) else str(x) for x in a))
        try:
            res = fmpy.simulate_fmu(str(unzip), stop_time=0.05, output_interval=0.01, validate=False,
                                    logger=logger, debug_logging=True)
            out[fmu] = [[float(x) for x in row] for row in res]
        except Exception as e:
            out[fmu] = f"{type(e).__name__}: {e} | {log[-3:]}"
    print("RESULT " + json.dumps(out))
''')


@pytest.mark.slow
@pytest.mark.parametrize("name", ODD_NAMES, ids=["space", "non-ascii", "percent", "hash", "mixed"])
def test_python_fmus_under_odd_resource_paths(python_fmus, tmp_path, name):
    fmus = [str(p) for p in python_fmus.values()]
    plain = _run(ODD_PATH_DRIVER, json.dumps({"fmus": fmus, "folder": str(tmp_path / "plain")}))
    odd = _run(ODD_PATH_DRIVER, json.dumps({"fmus": fmus, "folder": str(tmp_path / name / "fmus")}))
    for fmu in fmus:
        assert isinstance(odd[fmu], list), f"{Path(fmu).name} under {name!r}: {odd[fmu]}"
        assert len(odd[fmu]) == 6 and odd[fmu] == plain[fmu], Path(fmu).name


LAYER_DRIVER = textwrap.dedent(r'''
    import ctypes, json, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    fmu = sys.argv[1]
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    log = []
    def logger(env, name, status, category, message):
        log.append([int(status), message.decode("utf-8", "replace")])
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="raw")
    s.instantiate(loggingOn=True, callbacks=None)
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    out = {}
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([vr["fault_time"]], [0.025])
    s.setInteger([vr["mode"]], [1])
    s.exitInitializationMode()
    statuses = []
    t = 0.0
    for k in range(4):
        s.setReal([vr["u"]], [k + 1.0])
        try:
            s.doStep(currentCommunicationPoint=t, communicationStepSize=0.01)
            statuses.append(0)
        except FMICallException as e:
            statuses.append(e.status)
        t += 0.01
    out["statuses"] = statuses
    out["y_after_error"] = s.getReal([vr["y"]])[0]
    # FMU state: a state passed back is overwritten in place; serialise round trip
    st = s.getFMUstate()
    first = st.value
    s.setReal([vr["u"]], [42.0])
    s.fmi2GetFMUstate(s.component, ctypes.byref(st))
    out["same_pointer"] = st.value == first
    data = s.serializeFMUstate(st)
    st2 = s.deSerializeFMUstate(data)
    s.setReal([vr["u"]], [7.0])
    s.setFMUstate(st2)
    out["restored_u"] = s.getReal([vr["u"]])[0]
    s.freeFMUstate(st)
    s.freeFMUstate(st2)
    s.terminate()
    s.freeInstance()
    print("RESULT " + json.dumps(out))
    sys.stdout.flush()
''')


def test_an_exception_in_a_raw_slave_is_fmi2Error_and_the_instance_survives(raw_fmu):
    """FxRawHostile (a plain pythonfmu Fmi2Slave, no project guards) packed with our layer:
    do_step raises from t = 0.025 s on. pythonfmu 0.7.0's layer returned fmi2Error too but freed
    the instance on that path, so fmi2FreeInstance freed it again."""
    fmu = raw_fmu
    with zipfile.ZipFile(fmu) as zf:
        assert "binaries/linux64/FxRawHostile.so" in zf.namelist()
        assert not [n for n in zf.namelist() if n.startswith("binaries/win64/")]
    out = _run(LAYER_DRIVER, str(fmu))
    assert out["statuses"] == [0, 0, 3, 3]        # steps ending after 0.025 s raise
    assert out["y_after_error"] == 4.0            # the instance still answers
    assert out["same_pointer"] is True
    assert out["restored_u"] == 42.0              # the state stored with u = 42 came back


def test_the_error_text_reaches_the_fmi_log(raw_fmu):
    fmu = raw_fmu
    script = textwrap.dedent(r'''
        import json, sys
        import fmpy
        log = []
        def logger(*a):
            log.append(" ".join(x.decode("utf-8", "replace") if isinstance(x, bytes) else str(x) for x in a))
        try:
            fmpy.simulate_fmu(sys.argv[1], stop_time=0.1, output_interval=0.01, validate=False, logger=logger,
                              start_values={"fault_time": 0.05, "mode": 1})
            error = None
        except Exception as e:
            error = str(e)
        print("RESULT " + json.dumps({"error": error, "log": log}))
    ''')
    out = _run(script, str(fmu))
    assert out["error"] and "fmi2DoStep failed with status 3" in out["error"]
    hits = [ln for ln in out["log"] if "fmi2DoStep: RuntimeError: third-party fault at t=0.06" in ln]
    assert hits and " 3 " in hits[0], out["log"]


def test_without_a_compiler_the_build_keeps_pythonfmus_binary(tmp_path):
    """No C compiler: the Python FMUs carry pythonfmu's export binaries (linux64 and win64, under
    the model's name) and no bytecode, with one note per process however many FMUs are built."""
    import pythonfmu
    script = ("import sys; from pathlib import Path; from quadrotor_cosim.system.build.library import build_one; "
              "from quadrotor_cosim.system.build.declarations import source; "
              "[build_one(source(n), Path(sys.argv[1])) for n in ('Sensor', 'Trajectory')]")
    env = dict(os.environ, CC="no-such-compiler-here")
    res = subprocess.run([sys.executable, "-c", script, str(tmp_path)], capture_output=True, text=True, env=env,
                         cwd=str(tmp_path), timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    notes = [ln for ln in res.stderr.splitlines() if ln.startswith("note: Python FMUs keep pythonfmu's FMI binary")]
    assert len(notes) == 1 and "no-such-compiler-here" in notes[0], res.stderr   # one line per process
    export = Path(pythonfmu.__file__).parent / "resources" / "binaries"
    with zipfile.ZipFile(tmp_path / "Sensor.fmu") as zf:
        names = zf.namelist()
        assert zf.read("binaries/linux64/Sensor.so") == (export / "linux64" / "libpythonfmu-export.so").read_bytes()
        assert zf.read("binaries/win64/Sensor.dll") == (export / "win64" / "pythonfmu-export.dll").read_bytes()
    assert not [n for n in names if n.endswith(".pyc")]


def test_the_content_hash_covers_the_layer_source(tmp_path, monkeypatch):
    from quadrotor_cosim.system.build import layer
    src = discover()["Quadrotor"]
    before = python_fmu.digest(src)
    copy = tmp_path / "pyfmu.c"
    copy.write_bytes(layer.SOURCE.read_bytes() + b"\n/* edited */\n")
    monkeypatch.setattr(layer, "SOURCE", copy)
    assert python_fmu.digest(src) != before


def test_python_fmus_carry_bytecode_the_host_loads(python_fmus):
    """Every packed module has a checked-hash .pyc beside it (PEP 552: the source's hash, not its
    mtime, which extraction resets), and a host importing the FMU loads the modules from those
    files instead of compiling them."""
    import importlib.util
    _pyc_name = python_fmu._pyc_name
    for name, fmu in python_fmus.items():
        with zipfile.ZipFile(fmu) as zf:
            members = set(zf.namelist())
            sources = [n for n in members if n.startswith("resources/") and n.endswith(".py")]
            assert sources, name
            for src in sources:
                pyc = zf.read(_pyc_name(src))
                assert pyc[:4] == importlib.util.MAGIC_NUMBER, (name, src)
                assert int.from_bytes(pyc[4:8], "little") == 0b11, (name, src)   # hash-based, checked
                assert pyc[8:16] == importlib.util.source_hash(zf.read(src)), (name, src)
    fmu = python_fmus["Quadrotor"]
    script = ("import sys; from fmpy import simulate_fmu; "
              "r = simulate_fmu(sys.argv[1], stop_time=0.05); print('RESULT', len(r))")
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    res = subprocess.run([sys.executable, "-v", "-c", script, str(fmu)], capture_output=True, text=True,
                         timeout=300, cwd=str(ROOT), env=env)
    assert res.returncode == 0 and "RESULT 6" in res.stdout, res.stderr[-3000:]
    loaded = [ln for ln in res.stderr.splitlines()
              if ln.startswith("# code object from") and "qcosim_quadrotor_" in ln]
    assert loaded and all(ln.rstrip("'").endswith(".pyc") for ln in loaded), loaded[:5]


@pytest.mark.slow
def test_source_date_epoch_makes_a_python_fmu_reproducible(tmp_path):
    """With SOURCE_DATE_EPOCH two builds of a Python FMU, in two processes, are the same file byte
    for byte: the modelDescription's generationDateAndTime and every member's time are that epoch."""
    files = []
    for k in range(2):
        out = tmp_path / f"build{k}"
        script = ("import sys; from pathlib import Path; from quadrotor_cosim.system.build.library import build_one; "
                  "from quadrotor_cosim.system.build.declarations import source; "
                  "print('RESULT', '\"%s\"' % build_one(source('Sensor'), Path(sys.argv[1])))")
        env = dict(os.environ, SOURCE_DATE_EPOCH="1700000000")
        res = subprocess.run([sys.executable, "-c", script, str(out)], capture_output=True, text=True,
                             env=env, cwd=str(ROOT), timeout=300)
        assert res.returncode == 0, res.stderr[-3000:]
        files.append(out / "Sensor.fmu")
    assert files[0].read_bytes() == files[1].read_bytes()
    with zipfile.ZipFile(files[0]) as zf:
        assert b'generationDateAndTime="2023-11-14T22:13:20Z"' in zf.read("modelDescription.xml")
        assert {i.date_time for i in zf.infolist()} == {(2023, 11, 14, 22, 13, 20)}
        assert "binaries/linux64/Sensor.so" in zf.namelist()


def test_a_malformed_source_date_epoch_is_exit_2(tmp_path):
    env = dict(os.environ, SOURCE_DATE_EPOCH="-5")
    res = subprocess.run([sys.executable, "-m", "quadrotor_cosim.system.build", "Sensor"], capture_output=True, text=True,
                         env=env, cwd=str(ROOT), timeout=300)
    assert res.returncode == 2 and "SOURCE_DATE_EPOCH='-5'" in res.stderr and "Traceback" not in res.stderr
