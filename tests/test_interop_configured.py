"""Issue 26 item 2: an export runs what the scenario says in every master.

``scenarios/helix_noise_conventional.toml`` sets an Enumeration (``controller.law =
"conventional"``, the FMU's start is ``bioinspired``). libcosim 0.0.6 ignores Enumeration
variables and ECOS 0.7.2 cannot set them, so an archive that only binds the value runs the
wrong law there. Every export packs this project's FMUs with bound parameters as configured
builds (Python and native alike): their start values are the scenario's. Checked here with the
real libcosim and ECOS against our Jacobi master, with the Python FMUs and with the native ones;
without configuring, the command refuses (exit 2) naming the variable and the master, and the
unconfigured archive in ECOS's default ``init()`` does run something else (so the comparison
can fail).
"""
from __future__ import annotations

import zipfile

import pytest

from quadrotor_cosim.system.interop import ProjectConfigurer, compare_ecos_with_master, compare_with_master, load, main
from quadrotor_cosim.system.engine.interop import parameter_set_name

pytestmark = pytest.mark.interop

TOLERANCE = 1e-9      # issue 13 item 5: third-party masters against our Jacobi master
STOP = 2.0            # s: the laws differ from the first steps (3.5 relative at 2 s, issue 26)
SCENARIO = "helix_noise_conventional"


def _need_ecos():
    """ECOS runs in a child process with libtbb on its library path (engine/interop.py)."""
    import importlib.util
    if importlib.util.find_spec("ecospy") is None:
        pytest.skip("ecospy is not installed (extra interop)")


def _law_start(fmu) -> str:
    from fmpy import read_model_description
    md = read_model_description(str(fmu), validate=False)
    v = next(v for v in md.modelVariables if v.name == "law")
    items = {str(it.value): it.name for it in v.declaredType.items}
    return items.get(str(v.start), str(v.start))   # FMI 2.0 writes the item's value


@pytest.mark.slow
@pytest.mark.parametrize("native", [False, True], ids=["python-fmus", "native-fmus"])
def test_libcosim_and_ecos_run_the_conventional_law_of_the_scenario(native):
    pytest.importorskip("libcosimpy")
    _need_ecos()
    sc = load(SCENARIO, native, STOP)
    conf = ProjectConfigurer(parameter_set_name(sc))
    assert {"controller", "filter", "disturbance"} <= set(conf.will_configure(sc))
    names, rel, _, _ = compare_with_master(sc, configure=conf)
    assert max(rel) < TOLERANCE, max(zip(rel, names))
    controller = conf.configured["controller"]
    assert _law_start(controller) == "conventional"
    with zipfile.ZipFile(controller) as zf:   # the build of the right kind
        assert any(n.startswith("binaries/linux64/") for n in zf.namelist())
        assert any(n.endswith("_fmu.py") for n in zf.namelist()) != native
    names, rel, ft, _, _, _ = compare_ecos_with_master(sc, parameter_set=None, configure=conf)
    direct = [r for n, r in zip(names, rel) if n not in ft]
    assert max(direct) < TOLERANCE, max(zip(rel, names))


def test_an_unconfigured_archive_runs_another_law_in_ecos():
    """The check above can fail: ECOS's default init() on the FMUs as they are runs their own
    starts (the bioinspired law, no noise seed) and differs from our master."""
    _need_ecos()
    sc = load(SCENARIO, False, STOP)
    names, rel, ft, _, _, _ = compare_ecos_with_master(sc, parameter_set=None, configure=None)
    assert max(r for n, r in zip(names, rel) if n not in ft) > 1e-3


@pytest.mark.parametrize("master", ["libcosim", "ecos"])
def test_without_configuring_the_run_is_refused_naming_the_variable_and_the_master(master, capsys):
    assert main([master, SCENARIO, "--stop-time", "1", "--no-configure"]) == 2
    err = capsys.readouterr().err
    assert "controller.law" in err and {"libcosim": "libcosim 0.0.6", "ecos": "ECOS 0.7.2"}[master] in err, err


def test_export_without_configuring_names_what_libcosim_and_ecos_would_not_apply(tmp_path, capsys):
    out = tmp_path / "h.ssp"
    assert main(["export", SCENARIO, str(out), "--no-configure"]) == 0
    err = capsys.readouterr().err
    assert "controller.law" in err and "libcosim" in err and "ECOS" in err, err
    assert out.is_file()
