"""Issue 16: inputs told apart by content, --set, self-describing results (manifest, units,
MAT/HDF5), real-time pacing, the batch CSV formatting (the same bytes as value-by-value)."""
from __future__ import annotations

import hashlib
import json
import math
import os
import random
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
RUN = [sys.executable, str(ROOT / "system" / "run.py")]


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    """Archives handed to the runner are extracted into a per-test cache, not the user's."""
    monkeypatch.setenv("QUADROTOR_COSIM_CACHE", str(tmp_path / "cache"))


def _run(args, cwd=None):
    return subprocess.run(RUN + [str(a) for a in args], capture_output=True, text=True, cwd=cwd, timeout=300)


# ----------------------------------------------------------------------------- CSV rows
def test_batch_rows_are_the_bytes_of_value_by_value_formatting(monkeypatch):
    """The CSV text of rows of doubles (csvtext.text), with the fast path and with its fallback,
    is ``",".join(map(repr, row))`` per row, NaN and infinities included."""
    from array import array
    from quadrotor_cosim.system.engine import csvtext
    rng = random.Random(3)
    special = [0.0, -0.0, math.nan, math.inf, -math.inf, 5e-324, 1e300, -1e-7, 0.1, 1 / 3, 123456789.0, 1e16]
    for n in [1, 2, 13]:
        rows = [[rng.choice(special) if rng.random() < 0.3 else rng.uniform(-1e3, 1e3) * 10 ** rng.randint(-12, 12)
                 for _ in range(n)] for _ in range(200)]
        expected = "".join(",".join(map(repr, r)) + "\n" for r in rows).encode()
        flat = array("d", [x for r in rows for x in r])
        assert csvtext.text(flat, n) == expected
        assert csvtext.repr_text(rows) == expected
        with monkeypatch.context() as m:
            m.setattr(csvtext, "formatter", lambda: None)     # as without a C compiler
            assert csvtext.text(flat, n) == expected
    assert csvtext.text(array("d"), 3) == b"" and csvtext.repr_text([]) == b""


def test_fast_csv_text_is_repr_of_every_double_it_is_given(tmp_path, chain, monkeypatch):
    """The fast path (csvtext.formatter: orjson's digits, the C pass for repr's layout) against
    its fallback, repr, on random bit patterns (every exponent, subnormals), powers of two and ten
    and their neighbours, values around the 1e-5/1e-4 and 1e16 layout limits; a chunk with a NaN
    goes to repr; rows not of floats keep repr's text; and a run's results.csv is the same bytes
    with the fast path and without it."""
    import shutil
    import struct
    from array import array
    from quadrotor_cosim.system.engine import csvtext
    assert (csvtext.formatter() is not None) == (shutil.which(os.environ.get("CC", "cc")) is not None), \
        "orjson and numpy are dependencies: the fast path loads wherever there is a C compiler"
    rng = random.Random(16)
    values = [struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0] for _ in range(200000)]
    for e in range(-1074, 1024, 3):
        x = math.ldexp(1.0, e)
        values += [x, math.nextafter(x, 0.0), math.nextafter(x, math.inf)]
    values += [float(f"1e{e}") for e in range(-320, 309)] + [9999999999999998.0, 0.0001, 0.00001, -0.0]
    values += [s * rng.uniform(1e-5, 1e-4) for s in (1, -1) for _ in range(5000)]
    values += [s * rng.uniform(9e15, 2e16) for s in (1, -1) for _ in range(5000)]
    values += [10.00002, -100.000015, 0.00001, -0.00001, 0.000015, 1e-7, 1.5e-7, 1e-10, 1e21, 1e22]
    values = [x for x in values if math.isfinite(x)]
    rng.shuffle(values)
    rows = [values[k:k + 100] for k in range(0, len(values) - 99, 100)]
    expected = csvtext.repr_text(rows)
    flat = array("d", [x for r in rows for x in r])         # doubles as the C loop hands them over
    fast = csvtext.formatter()
    if fast is not None:
        assert fast(flat, 100) == expected
    assert csvtext.text(flat, 100) == expected
    flat[705] = math.inf                                    # null from orjson: the chunk goes to repr
    assert fast is None or fast(flat, 100) is None
    assert csvtext.text(flat, 100) == csvtext.repr_text(
        [flat[k:k + 100].tolist() for k in range(0, len(flat), 100)])
    from quadrotor_cosim.system.engine.results import CsvStream
    mixed = [[1.5, 2, True]]                                # not floats: repr's text, as before
    stream = CsvStream(tmp_path / "mixed", ["a", "b"])
    for row in mixed * 3:
        stream(row)
    assert stream.close(True).read_text() == "time,a,b\n" + "1.5,2,True\n" * 3

    from quadrotor_cosim.system.engine.execution import run_scenario
    from quadrotor_cosim.system.engine.scenario import load_scenario
    sc = load_scenario(chain, {"stop_time": 25.0})
    run_scenario(sc, tmp_path / "c")
    monkeypatch.setattr(csvtext, "formatter", lambda: None)  # as without a C compiler
    run_scenario(sc, tmp_path / "py")
    assert (tmp_path / "c" / "results.csv").read_bytes() == (tmp_path / "py" / "results.csv").read_bytes()


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (Linux)")
def test_after_a_failed_write_the_csv_stream_writes_nothing_more(tmp_path):
    """A full disk (/dev/full behind the staging file): the write error is raised, and raised
    again by every later flush and by close, which write nothing more (before, close wrote the
    failed chunk again after its partial first copy) and publish no file."""
    from quadrotor_cosim.system.engine.results import CsvStream
    (tmp_path / "results.csv.part").symlink_to("/dev/full")
    stream = CsvStream(tmp_path, ["a"], chunk_rows=10)
    with pytest.raises(OSError, match="No space left") as first:
        for k in range(10_000):
            stream([float(k), 0.5])
    assert stream.rows < 10_000
    with pytest.raises(OSError) as again:
        stream.flush()
    assert again.value is first.value
    with pytest.raises(OSError) as at_close:
        stream.close(False)
    assert at_close.value is first.value
    assert sorted(f.name for f in tmp_path.iterdir()) == ["results.csv.part"]


# ----------------------------------------------------------------------------- pacing
class FakeClock:
    def __init__(self):
        self.t, self.sleeps = 100.0, []

    def __call__(self):
        return self.t

    def sleep(self, s):
        assert s > 0
        self.sleeps.append(s)
        self.t += s + 0.0001          # every sleep overshoots by 0.1 ms


def test_pacer_sleeps_to_each_deadline_and_counts_overruns():
    from quadrotor_cosim.system.engine.pacing import Pacer
    clk = FakeClock()
    p = Pacer(0.01, 2.0, clock=clk, sleep=clk.sleep)    # period 5 ms
    work = [0.001, 0.001, 0.008, 0.001, 0.001]          # the third step overruns by 3 ms
    p()
    for w in work:
        clk.t += w
        p()
    r = p.report()
    assert r["points"] == 5 and r["overruns"] == 1
    assert len(clk.sleeps) == 4                          # one sleep per early point, no polling
    assert r["lateness_ms"]["max"] == pytest.approx(3.1, abs=1e-6)   # 0.1 ms overshoot + 8 ms - 5 ms
    assert r["lateness_ms"]["p50"] == pytest.approx(0.1, abs=1e-6)


def test_pacer_refuses_a_bad_factor():
    from quadrotor_cosim.system.engine import ConfigurationError
    from quadrotor_cosim.system.engine.pacing import Pacer
    for bad in (0, -1, math.inf, math.nan):
        with pytest.raises(ConfigurationError, match="real-time"):
            Pacer(0.01, bad)


# ----------------------------------------------------------------------------- a fixture system
@pytest.fixture
def chain(tmp_path, fixture_fmus):
    from quadrotor_cosim.system.engine.ssp import write_ssd
    ssd = tmp_path / "chain.ssd"
    write_ssd(ssd, "chain",
              [{"name": "src", "source": str(fixture_fmus["FxRamp"]), "connectors": [("y", "output", "Real", "m")],
                "parameters": [("a", "Real", 2.0)]},
               {"name": "gain", "source": str(fixture_fmus["FxGain"]),
                "connectors": [("u", "input", "Real", "m"), ("y", "output", "Real", "m")],
                "parameters": [("k", "Real", -1.5)]}],
              [("src", "y", "gain", "u")], stop_time=0.5)
    scen = tmp_path / "chain.toml"
    scen.write_text('ssd = "chain.ssd"\nstop_time = 0.5\noutputs = ["src.y", "gain.y"]\n')
    return scen


def test_real_time_run_takes_its_simulated_time_and_reports_jitter(tmp_path, chain):
    from quadrotor_cosim.system.engine.execution import run_scenario
    from quadrotor_cosim.system.engine.scenario import load_scenario
    sc = load_scenario(chain)
    t0 = time.perf_counter()
    info = run_scenario(sc, tmp_path / "rt", real_time=1.0)
    wall = time.perf_counter() - t0
    rt = info["real_time"]
    assert rt["points"] == 50 and rt["factor"] == 1.0
    assert wall >= 0.45, wall                       # 0.5 s simulated at factor 1
    assert 0.5 <= rt["span_s"] < 0.5 + 0.25         # t_0 to t_50 on the wall clock: never ahead
    assert set(rt["lateness_ms"]) == {"p50", "p99", "max"}
    assert 0 <= rt["lateness_ms"]["p50"] <= rt["lateness_ms"]["p99"] <= rt["lateness_ms"]["max"]
    on_disk = json.loads((tmp_path / "rt" / "metrics.json").read_text())["real_time"]
    assert on_disk == rt


def test_manifest_units_and_mat_describe_the_run(tmp_path, chain, fixture_fmus):
    from scipy.io import loadmat
    from quadrotor_cosim.system.engine.description import describe
    out = tmp_path / "o"
    p = _run([chain, "--out", out, "--format", "mat5", "--set", "gain.k=2.5", "--set", "src.a=3"])
    assert p.returncode == 0, p.stderr
    man = json.loads((out / "manifest.json").read_text())
    fmu = fixture_fmus["FxGain"]
    g = man["components"]["gain"]
    assert g["sha256"] == hashlib.sha256(fmu.read_bytes()).hexdigest()
    assert g["guid"] == describe(fmu, "t").guid
    assert g["parameters"]["k"] == 2.5 and man["components"]["src"]["parameters"]["a"] == 3.0
    assert "--set" in man["command"] and man["packages"]["fmpy"]
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    units = json.loads((out / "results.units.json").read_text())
    assert list(units) == header and units["time"] == "s" and units["gain.y"] == "m"
    mat = loadmat(out / "results.mat")
    assert mat["data"].shape == (51, len(header))
    assert [str(x[0]) for x in mat["names"].ravel()] == header
    last = (out / "results.csv").read_text().splitlines()[-1].split(",")
    assert mat["gain_y"].ravel()[-1] == float(last[header.index("gain.y")])
    assert float(last[header.index("gain.y")]) == 2.5 * float(last[header.index("src.y")])


def test_mat_is_the_dymola_layout_that_dymat_and_scipy_read_exactly(tmp_path, chain):
    """--format mat: the Dymola/OpenModelica trajectory layout (MAT v4, binTrans), read by DyMat
    (an independent reader of Dymola and OpenModelica result files) and by scipy.io.loadmat;
    every value equal to the CSV's text read as a float; units and descriptions carried; the
    parameters the run used in data_1."""
    DyMat = pytest.importorskip("DyMat")
    from scipy.io import loadmat
    out = tmp_path / "o"
    p = _run([chain, "--out", out, "--format", "mat", "--set", "gain.k=2.5"])
    assert p.returncode == 0, p.stderr
    lines = (out / "results.csv").read_text().splitlines()
    header = lines[0].split(",")
    csv_rows = [[float(x) for x in line.split(",")] for line in lines[1:]]
    assert json.loads((out / "metrics.json").read_text())["results_mat"] == "results.mat"

    d = DyMat.DyMatFile(str(out / "results.mat"))
    assert sorted(d.names(2)) == sorted(header[1:])
    for j, col in enumerate(header[1:], start=1):
        assert d.data(col).tolist() == [r[j] for r in csv_rows], col
    t, t_name, _ = d.abscissa("gain.y")
    assert t_name == "time" and t.tolist() == [r[0] for r in csv_rows]
    assert d.description("gain.y") == "k*u [m]" and d.description("src.y").endswith("[m]")
    assert d.block("gain.k") == 1 and d.data("gain.k").tolist() == [2.5, 2.5]
    assert d.description("gain.k") == "gain [1]"              # the unit the FMU declares
    assert d.data("src.a").tolist() == [2.0, 2.0] and d.description("src.a") == "slope [m/s]"

    m = loadmat(out / "results.mat")                          # the same file as plain matrices
    assert [a.rstrip() for a in m["Aclass"]] == ["Atrajectory", "1.1", "", "binTrans"]
    names = ["".join(c).rstrip() for c in zip(*m["name"])]
    assert names[:len(header)] == header
    assert m["data_2"].shape == (len(header), len(csv_rows))
    assert m["data_2"].T.tolist() == csv_rows
    assert m["dataInfo"][:, 0].tolist() == [0, 1, 0, -1]
    assert m["data_1"][0].tolist() == [csv_rows[0][0], csv_rows[-1][0]]


@pytest.mark.parametrize("item, message", [
    ("gain.k=abc", "expected a number"), ("gain.kk=1", "did you mean 'k'"),
    ("nobody.k=1", "no component 'nobody'"), ("gain=1", "expected component.parameter=value")])
def test_bad_set_is_exit_2_with_nothing_written(tmp_path, chain, item, message):
    out = tmp_path / "o"
    p = _run([chain, "--out", out, "--set", item])
    assert p.returncode == 2 and message in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert not out.exists() or not any(out.iterdir())


def test_fmu_and_ssp_are_told_apart_by_content_and_run(tmp_path, chain, fixture_fmus):
    from quadrotor_cosim.system.engine.ssp import pack_ssp
    fmu = tmp_path / "renamed.bin"                       # the name says nothing
    fmu.write_bytes(fixture_fmus["FxRamp"].read_bytes())
    p = _run([fmu, "--out", tmp_path / "f"])
    assert p.returncode == 0, p.stderr
    header = (tmp_path / "f" / "results.csv").read_text().splitlines()[0]
    assert header.startswith("time,") and ".y" in header       # every output recorded
    from quadrotor_cosim.system.engine.ssp import write_ssd
    ssd = tmp_path / "packed.ssd"
    write_ssd(ssd, "packed",
              [{"name": "src", "source": "resources/FxRamp.fmu", "connectors": [("y", "output", "Real", "m")]},
               {"name": "gain", "source": "resources/FxGain.fmu",
                "connectors": [("u", "input", "Real", "m"), ("y", "output", "Real", "m")],
                "parameters": [("k", "Real", 4.0)]}],
              [("src", "y", "gain", "u")], stop_time=0.3)
    archive = pack_ssp(ssd, {k: fixture_fmus[k] for k in ("FxRamp", "FxGain")}, tmp_path / "chain.archive")
    p = _run([archive, "--out", tmp_path / "s"], cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    lines = (tmp_path / "s" / "results.csv").read_text().splitlines()
    assert len(lines) == 1 + 31                          # the SSD's DefaultExperiment: 0.3 s
    row = dict(zip(lines[0].split(","), map(float, lines[-1].split(","))))
    assert row["gain.y"] == 4.0 * row["src.y"]


def test_anything_else_is_exit_2_naming_the_file(tmp_path):
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(bytes(range(256)))
    notoml = tmp_path / "notes.toml"
    notoml.write_text("this is = = not toml\n")
    z = tmp_path / "other.zip"
    with zipfile.ZipFile(z, "w") as zf:
        zf.writestr("readme.txt", "hi")
    for f, what in [(junk, "not an SSP archive, an FMU or a scenario"), (notoml, "malformed TOML"),
                    (z, "neither SystemStructure.ssd"), (tmp_path / "missing.toml", "file not found")]:
        p = _run([f, "--out", tmp_path / "o"])
        assert p.returncode == 2 and str(f) in p.stderr and what in p.stderr, p.stderr
        assert "Traceback" not in p.stderr


def test_a_complete_result_is_not_overwritten_by_another_scenario_of_the_same_name(tmp_path, chain):
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "chain.ssd").write_bytes(chain.with_suffix(".ssd").read_bytes())
    twin = other / "chain.toml"
    twin.write_text(chain.read_text().replace("stop_time = 0.5", "stop_time = 0.2"))
    out = tmp_path / "o"
    assert _run([chain, "--out", out]).returncode == 0
    before = (out / "results.csv").read_bytes()
    p = _run([twin, "--out", out])
    assert p.returncode == 2 and "another scenario" in p.stderr and str(chain) in p.stderr, p.stderr
    assert (out / "results.csv").read_bytes() == before
    assert _run([chain, "--out", out]).returncode == 0          # the same scenario may re-run


def test_export_writes_ssv_files_that_are_read_back_and_run(tmp_path, chain, fixture_fmus):
    """interop export --ssv: parameters in resources/<component>.ssv (ParameterBinding source);
    our reader and fmpy's read them, and the archive runs with them (k = 2.5 from the .ssv)."""
    import subprocess as sp
    from fmpy.ssp.ssd import read_ssd as fmpy_read_ssd
    from quadrotor_cosim.system.engine.ssp import read_ssd
    scen = chain.with_name("ssv.toml")
    scen.write_text(chain.read_text() + "[parameters.gain]\nk = 2.5\n")
    archive = tmp_path / "chain.ssp"
    p = sp.run([sys.executable, "-m", "quadrotor_cosim.system.interop", "export", str(scen), str(archive), "--ssv"],
               capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 0, p.stderr
    names = zipfile.ZipFile(archive).namelist()
    assert "resources/gain.ssv" in names and "resources/src.ssv" in names
    assert b"<ssd:ParameterValues" not in zipfile.ZipFile(archive).read("SystemStructure.ssd")   # not inline
    sd = read_ssd(archive)
    assert sd.components["gain"].parameters == {"k": 2.5} and sd.components["src"].parameters["a"] == 2.0
    assert {e.name for e in fmpy_read_ssd(str(archive)).system.elements} == {"src", "gain"}
    out = tmp_path / "o"
    p = _run([archive, "--out", out])
    assert p.returncode == 0, p.stderr
    lines = (out / "results.csv").read_text().splitlines()
    row = dict(zip(lines[0].split(","), map(float, lines[-1].split(","))))
    assert row["gain.y"] == 2.5 * row["src.y"]


def test_ssd_with_a_missing_ssv_file_is_exit_2_naming_it(tmp_path, chain):
    ssd = chain.with_suffix(".ssd")
    text = ssd.read_text()
    start = text.index("<ssd:ParameterBindings>", text.index('name="gain"'))
    end = text.index("</ssd:ParameterBindings>", start) + len("</ssd:ParameterBindings>")
    ssd.write_text(text[:start] + '<ssd:ParameterBindings><ssd:ParameterBinding source="gain.ssv"/>'
                   "</ssd:ParameterBindings>" + text[end:])
    p = _run([chain, "--out", tmp_path / "o"])
    assert p.returncode == 2 and "gain.ssv" in p.stderr and "not found" in p.stderr, p.stderr


def test_hdf5_holds_every_column_with_its_unit(tmp_path, chain):
    h5py = pytest.importorskip("h5py")
    out = tmp_path / "o"
    p = _run([chain, "--out", out, "--format", "hdf5"])
    assert p.returncode == 0, p.stderr
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    with h5py.File(out / "results.h5") as f:
        g = f["results"]
        assert list(g.attrs["names"]) == header and g["data"].shape == (51, len(header))
        assert g["gain.y"].attrs["unit"] == "m" and g["time"].attrs["unit"] == "s"


def test_console_command_dispatches_and_names_the_missing_extra(monkeypatch, capsys):
    from quadrotor_cosim.system import cli
    assert cli.main(["nonsense"]) == 2 and "unknown command" in capsys.readouterr().err
    assert cli.main(["info"]) == 0 and "FMU builds:" in capsys.readouterr().out

    def no_dask(name):
        raise ModuleNotFoundError("No module named 'dask'", name="dask")
    monkeypatch.setattr(cli.importlib, "import_module", no_dask)
    assert cli.main(["sweep", "x.toml"]) == 2
    assert "pip install 'quadrotor-cosim[sweep]'" in capsys.readouterr().err


# ----------------------------------------------------------------------------- sweep command
SMALL_SWEEP = """
scenario = "{scenario}"
stop_time = 1.0
seeds = [1, 2]

[set]
"metrics.transient" = 0.5

[grid]
"parameters.disturbance.scale" = [1.0, 4.0]
"""


@pytest.mark.slow
@pytest.mark.parametrize("fmt, magic", [("svg", b"<?xml"), ("pdf", b"%PDF-")])
def test_sweep_figure_in_the_format_asked_for(tmp_path, fmt, magic):
    """python system/sweep.py --figure-format svg|pdf: the sweep figure as a vector file (4 runs
    of 1 s, in this process: --serial); an unknown format is a usage error (exit 2)."""
    sweep = tmp_path / "small.toml"
    sweep.write_text(SMALL_SWEEP.format(scenario=(ROOT / "scenarios" / "default.toml").as_posix()))
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, str(ROOT / "system" / "sweep.py"), str(sweep), "--out", str(out),
                        "--serial", "--figure-format", fmt], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    figure = out / f"metrics_by_parameter.{fmt}"
    assert figure.read_bytes().startswith(magic) and f"summary: {figure}" in p.stdout
    assert not (out / "metrics_by_parameter.png").exists()
    bad = subprocess.run([sys.executable, str(ROOT / "system" / "sweep.py"), str(sweep), "--figure-format",
                          "gif"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--figure-format" in bad.stderr


@pytest.mark.parametrize("script, args, extra", [
    ("sweep.py", ["scenarios/sweeps/seeds_and_scale.toml"], "sweep"),
    ("tune.py", ["scenarios/tuning/default_200x5.toml"], "tune"),
])
def test_a_failing_import_of_dask_is_one_line_naming_the_extra(tmp_path, script, args, extra):
    """A dask whose import fails (a real ImportError: a package of that name first on
    PYTHONPATH that raises it) gives the console command's one line and exit 2, no traceback,
    nothing written."""
    shadow = tmp_path / "shadow" / "dask"
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text('raise ImportError("dask is broken here (test)")\n')
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "shadow"))
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, str(ROOT / "system" / script)] + args + ["--out", str(out)],
                       capture_output=True, text=True, timeout=120, cwd=ROOT, env=env)
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip() == f"error: this needs the optional package 'dask': pip install 'quadrotor-cosim[{extra}]'"
    assert not out.exists()


def test_console_output_into_a_closed_pipe_is_no_traceback():
    """`quadrotor-cosim build --list --files | head -1`: the reader leaves early."""
    code = ("import sys; sys.argv = ['quadrotor-cosim', 'build', '--list', '--files']; "
            "from quadrotor_cosim.system.cli import console; console()")
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()
    proc.stdout.close()                      # as head does after its line
    err = proc.stderr.read()
    proc.wait(timeout=120)
    assert first.strip() and "Traceback" not in err and "BrokenPipe" not in err, err
    assert proc.returncode == 0
