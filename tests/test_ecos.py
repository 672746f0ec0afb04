"""Our exported .ssp in ECOS (PyPI ``ecospy`` 0.7.2, a C++ co-simulation engine).

ECOS runs in a subprocess (system/engine/interop.py ``run_ecos``) with the venv's ``lib`` on
LD_LIBRARY_PATH for ``libtbb.so.12``, so a native crash cannot take pytest down.

What ECOS does with the archive, measured here (docs/interoperability.md):

* it groups the inline parameter sets of all components by name; the archive has one,
  named after the scenario, and ``init(parameter_set="default")`` applies it: every output
  without direct feedthrough matches our Jacobi master within 1e-9 relative over 63 s, and
  the sensor's outputs (direct feedthrough, read after ECOS's exchange) match our next row;
* its default ``init()`` applies no parameter set at all (ECOS's ``simulation::init`` applies a
  set only when named): with the library's FMUs the run is their own defaults, which differ
  from the scenario; with configured FMUs (``export --native``, the default) their defaults ARE
  the scenario's values, and the default ``init()`` matches our Jacobi master;
* it registers no Enumeration variables, so an Enumeration parameter other than the FMU's start
  value cannot reach an unconfigured FMU: ``python -m quadrotor_cosim.system.interop ecos --no-configure``
  refuses such a scenario; configured FMUs carry it as their start.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

if importlib.util.find_spec("ecospy") is None:   # not imported here: it needs LD_LIBRARY_PATH
    pytest.skip("ecospy is not installed (pip install -e .[interop])", allow_module_level=True)

from quadrotor_cosim.system.interop import NativeConfigurer, compare_ecos_with_master, load, main  # noqa: E402

pytestmark = pytest.mark.interop

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "scenarios" / "default.toml"
CONVENTIONAL = ROOT / "scenarios" / "helix_noise_conventional.toml"   # law = "conventional"


@pytest.mark.slow
def test_ecos_with_the_parameter_set_matches_our_jacobi_master():
    sc = load(str(DEFAULT), native=True)
    names, rel, ft, ours, theirs, t_err = compare_ecos_with_master(sc)
    assert ours.shape == theirs.shape and ours[-1, 0] == 63.0 and t_err < 1e-9
    direct = [i for i, n in enumerate(names) if n not in ft]
    assert len(direct) >= 50 and any(names[i] == "plant.x" for i in direct)
    worst = max(direct, key=lambda i: rel[i])
    assert rel[worst] < 1e-9, (names[worst], rel[worst])
    sensor = [i for i, n in enumerate(names) if n.startswith("sensor.")]
    assert sensor and all(names[i] in ft for i in sensor)
    assert max(rel[i] for i in sensor) < 1e-9, [(names[i], rel[i]) for i in sensor]
    assert ours[-1, 1 + names.index("plant.z")] > 10.0      # the helix was flown


def test_ecos_default_init_applies_no_parameter_set():
    sc = load(str(DEFAULT), native=True, stop_time=2.0)
    names, rel, ft, _, _, _ = compare_ecos_with_master(sc, parameter_set=None)
    direct = {n: rel[i] for i, n in enumerate(names) if n not in ft}
    # the noise seed and Q/R of the scenario are not applied: the disturbance differs at once
    assert max(v for n, v in direct.items() if n.startswith("disturbance.")) > 1e-3, direct


def _direct_worst(names, rel, ft):
    direct = [i for i, n in enumerate(names) if n not in ft]
    worst = max(direct, key=lambda i: rel[i])
    return names[worst], rel[worst], len(direct)


@pytest.mark.slow
def test_ecos_default_init_on_configured_fmus_matches_our_jacobi_master():
    sc = load(str(DEFAULT), native=True, stop_time=2.0)
    names, rel, ft, ours, theirs, t_err = compare_ecos_with_master(
        sc, parameter_set=None, configure=NativeConfigurer(sc.name))
    name, worst, n = _direct_worst(names, rel, ft)
    print(f"\nECOS default init(), configured default, 2 s: {worst:.3e} ({name}) over {n} outputs")
    assert n >= 50 and worst < 1e-9, (name, worst)
    sensor = [i for i, n in enumerate(names) if n.startswith("sensor.")]
    assert max(rel[i] for i in sensor) < 1e-9, [(names[i], rel[i]) for i in sensor]


def test_an_enumeration_ecos_cannot_set_is_refused_unconfigured(tmp_path, capsys):
    toml = tmp_path / "conventional.toml"
    toml.write_text(f'extends = "{DEFAULT.as_posix()}"\n[parameters.controller]\nlaw = "conventional"\n')
    assert main(["ecos", str(toml), "--native", "--no-configure", "--stop-time", "0.1"]) == 2
    err = capsys.readouterr().err
    assert "controller.law" in err and "Enumeration" in err and "--no-configure" in err


@pytest.mark.slow
def test_a_configured_enumeration_runs_in_ecos_with_its_default_init(capsys):
    """law = "conventional" baked into the controller: ECOS's default init() needs to set nothing."""
    assert main(["ecos", str(CONVENTIONAL), "--native", "--default-init", "--stop-time", "2"]) == 0
    out = capsys.readouterr().out
    assert "default init(), configured FMUs" in out, out
    print(out.splitlines()[0])
    # the same run with the library's FMUs and the parameter set: the law cannot be set (ECOS skips
    # Enumerations), the controller runs bioinspired, and the difference shows it
    sc = load(str(CONVENTIONAL), native=True, stop_time=2.0)
    names, rel, ft, _, _, _ = compare_ecos_with_master(sc)
    name, worst, _ = _direct_worst(names, rel, ft)
    assert worst > 1e-6, (name, worst)
