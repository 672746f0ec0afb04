"""Property test (hypothesis): generated scenario files, FMU archives and command lines.

Whatever the input, ``system/run.py`` exits 0, 1 or 2 with no traceback, writes nothing outside
its output folder (and the folder's lock), and an existing result is left byte for byte intact
when the input is refused (exit 2), or replaced by one whole new result (0 or 1).
Bounded: 30 examples, stop times of at most 0.2 s.
"""
from __future__ import annotations

import json
import shutil
import tempfile
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from hostile import build_hostile_c, hostile_system
from quadrotor_cosim.system.run import main as run_main

pytestmark = pytest.mark.system


@pytest.fixture(scope="module")
def fx(tmp_path_factory, fixture_fmus):
    d = tmp_path_factory.mktemp("prop_fmus")
    return {"ramp": fixture_fmus["FxRamp"], "c": build_hostile_c(d)}


numbers = st.one_of(st.sampled_from([0.0, 0.05, 0.1, 0.105, 0.2, -1.0, 1e-10, 1e308]),
                    st.floats(allow_nan=True, allow_infinity=True, width=32))
toml_values = st.one_of(numbers.map(lambda x: repr(x).replace("nan", "nan").replace("inf", "inf")),
                        st.sampled_from(['"x"', "true", "[]", "[0.0, 1.0]", "[1.0, 0.0]", "[-1.0, 0.01]", "{}", "5",
                                         '"process"', '"none"', '"../base.toml"']))
keys = st.sampled_from(["stop_time", "step", "seed", "algorithm", "order", "outputs", "extends", "plots",
                        "application", "stop_tme", '"bounds"."bad.y"', '"bounds".plantx',
                        "components.bad.isolation", "components.bad.timeout", "components.bad.map.u",
                        "components.bad.map.uu", "components.bad.drop", "parameters.bad.fault_time",
                        "parameters.bad.mode", "parameters.src.a", "metrics.x"])
garbage = st.one_of(st.just(b""), st.just(b""), st.just(b""), st.just(b""), st.binary(max_size=12), st.sampled_from([b"\xff\xfe", b"[[[", b"= 1\n", b"\x00"]))


@st.composite
def scenarios(draw):
    lines = ['extends = "base.toml"']
    for k, v in draw(st.lists(st.tuples(keys, toml_values), max_size=2, unique_by=lambda kv: kv[0])):
        if k == "parameters.bad.mode":
            v = draw(st.sampled_from(["0", "5", '"x"', "1.5"]))   # never a crash in this process
        lines.append(f"{k} = {v}")
    if draw(st.booleans()):
        lines.append("stop_time = 0.1")
    text = "\n".join(dict.fromkeys(lines)).encode() + b"\n" + draw(garbage)
    return text


@st.composite
def archives(draw):
    return draw(st.one_of(st.none(), st.none(), st.none(), st.tuples(st.sampled_from(["truncate", "flip", "member", "nomd"]),
                                               st.integers(0, 10**6),
                                               st.sampled_from(["../x.txt", "/abs.txt", "ok.txt", "a/../../y"]))))


cmdlines = st.lists(st.one_of(st.tuples(st.just("--stop-time"), st.sampled_from(["0.1", "0.105", "-1", "x", "nan"])),
                              st.tuples(st.just("--algorithm"), st.sampled_from(["jacobi", "gauss-seidel", "x"])),
                              st.tuples(st.just("--seed"), st.sampled_from(["1", "-3", "x"])),
                              st.tuples(st.sampled_from(["--isolate", "--no-plots", "--bogus"]))),
                    max_size=3)


def _mutate(src: Path, dest: Path, how) -> Path:
    kind, at, name = how
    data = bytearray(src.read_bytes())
    if kind == "truncate":
        data = data[: at % len(data)]
    elif kind == "flip":
        data[at % len(data)] ^= 0xFF
    dest.write_bytes(bytes(data))
    if kind in ("member", "nomd"):
        with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
            for item in zin.infolist():
                if not (kind == "nomd" and item.filename == "modelDescription.xml"):
                    zout.writestr(item, zin.read(item.filename))
            if kind == "member":
                zout.writestr(name, "payload")
    return dest


def _files(root: Path) -> dict:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(text=scenarios(), archive=archives(), argv=cmdlines)
def test_any_input_exits_0_1_2_without_traceback_or_stray_files(fx, text, archive, argv):
    import io
    import sys
    work = Path(tempfile.mkdtemp(prefix="prop_"))
    try:
        good = hostile_system(work, fx["ramp"], fx["c"], {"mode": 0}, name="base.toml", stop_time=0.2)
        out = work / "out"
        assert run_main([str(good), "--out", str(out), "--no-plots"]) == 0
        if archive is not None:
            bad = _mutate(fx["c"], work / "mutated.fmu", archive)
            text = text + f'\n[components.bad]\nfmu = "{bad}"\n'.encode()
        scen = work / "gen.toml"
        scen.write_bytes(text)
        before_out = _files(out)
        before_rest = {k: v for k, v in _files(work).items() if not k.startswith(("out/", ".out"))}
        err = io.StringIO()
        old = sys.stderr
        sys.stderr = err
        try:
            rc = run_main([str(scen), "--out", str(out), "--no-plots",
                           *[a for t in argv for a in t]])
        finally:
            sys.stderr = old
        msg = err.getvalue()
        event(f"exit {rc}")
        assert rc in (0, 1, 2), msg
        assert "Traceback" not in msg, msg
        after_rest = {k: v for k, v in _files(work).items() if not k.startswith(("out/", ".out"))}
        assert after_rest == before_rest   # nothing written outside the output folder
        assert sorted(p.name for p in work.iterdir() if p.name.startswith(".out")) == [".out.lock"]
        if rc == 2:
            assert _files(out) == before_out, msg
        else:   # one whole new result
            info = json.loads((out / "metrics.json").read_text())
            assert (out / info["results"]).is_file() and info["complete"] is (rc == 0)
    finally:
        shutil.rmtree(work, ignore_errors=True)
