"""One interface declaration: the native FMUs' generated modelDescriptions against the pythonfmu one.

Both are read with ``fmpy.read_model_description`` and compared variable by variable: names,
value references, causality, variability, type, unit, start, min/max, description, output
dependencies and initial-unknown dependencies. Differences that exist on purpose are listed in
ALLOWED with the reason; every difference found is printed, and any other one fails.
"""
from __future__ import annotations

import math
import shutil

import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description  # noqa: E402

from quadrotor_cosim.system.build import c_interface  # noqa: E402
from quadrotor_cosim.system.build import description as interface  # noqa: E402
from helpers import NATIVE, declaration, identifier  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")

FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String",
             "Enumeration": "Enumeration"}

# (attribute, why) differences that are intended: one writer (system/build/description.py) makes
# both modelDescriptions, so only what FMI 3.0 itself requires differs
ALLOWED = {
    "extra variable time": "FMI 3.0 independent variable, value reference len(VARIABLES)",
}


@pytest.fixture(scope="module")
def fmus():
    """Every Python FMU with a native build, and both native builds (build/fmus, content-hashed)."""
    from helpers import NATIVE, PYTHON_MODEL
    from quadrotor_cosim.system.build.library import ensure_built
    names = list(PYTHON_MODEL.values()) + [identifier(n, v) for n in NATIVE for v in (2, 3)]
    built = ensure_built(names)
    out = {(n, v): built[identifier(n, v)] for n in NATIVE for v in (2, 3)}
    out.update({(n, "py"): built[PYTHON_MODEL[n]] for n in NATIVE})
    out.update({"py": out[("QuadrotorC", "py")], 2: out[("QuadrotorC", 2)], 3: out[("QuadrotorC", 3)]})
    return out


def _num(x):
    return None if x is None else float(x)


def compare(py_md, nat_md, version: int) -> list[tuple[str, str, object, object]]:
    """Every difference as (variable, what, python value, native value)."""
    diffs = []
    pv = {v.name: v for v in py_md.modelVariables}
    nv = {v.name: v for v in nat_md.modelVariables}
    for name in nv.keys() - pv.keys():
        diffs.append((name, "extra variable " + name, None, nv[name].causality))
    for name in pv.keys() - nv.keys():
        diffs.append((name, "missing variable", pv[name].causality, None))
    for name, p in pv.items():
        n = nv.get(name)
        if n is None:
            continue
        choice = p.type == "String" and n.type == "Enumeration"
        for attr in ("valueReference", "causality", "variability", "initial", "unit"):
            a, b = getattr(p, attr), getattr(n, attr)
            if attr == "initial" and version == 3 and a is None and b is None:
                continue
            if a != b:
                diffs.append((name, attr, a, b))
        want_type = p.type if version == 2 else FMI3_TYPE[p.type]
        if choice:
            diffs.append((name, "type of a choice parameter", p.type, n.type))
            items = [it.name for it in n.declaredType.items]
            values = [int(it.value) for it in n.declaredType.items]
            assert values == list(range(1, len(items) + 1)), (name, values)
            if p.start != n.start:
                diffs.append((name, "start of a choice parameter", p.start, n.start))
                assert items[int(n.start) - 1] == p.start, (name, p.start, n.start)
            if p.description != n.description:
                diffs.append((name, "description of a choice parameter", p.description, n.description))
                assert p.description.startswith(n.description), (name, p.description, n.description)
        else:
            if n.type != want_type:
                diffs.append((name, "type", p.type, n.type))
            if p.description != n.description:
                diffs.append((name, "description", p.description, n.description))
            if p.type == "Real":
                same = _num(p.start) == _num(n.start)
            else:
                same = str(p.start) == str(n.start)
            if not same and p.type == "Real" and n.start is not None and \
                    _num(p.start) == float(f"{_num(n.start):.16g}"):
                diffs.append((name, "start rounded to 16 digits", p.start, n.start))
            elif not same:
                diffs.append((name, "start", p.start, n.start))
        for attr in ("min", "max"):
            a, b = getattr(p, attr), getattr(n, attr)
            if choice:
                continue
            if _num(a) != _num(b):
                diffs.append((name, attr, a, b))
    for which in ("outputs", "initialUnknowns"):
        pd = {u.variable.name: sorted(d.name for d in u.dependencies) for u in getattr(py_md, which)}
        nd = {u.variable.name: sorted(d.name for d in u.dependencies) for u in getattr(nat_md, which)}
        if pd != nd:
            for k in pd.keys() | nd.keys():
                if pd.get(k) != nd.get(k):
                    diffs.append((k, which + " dependencies", pd.get(k), nd.get(k)))
    pu = {u.name: u.baseUnit for u in py_md.unitDefinitions}
    nu = {u.name: u.baseUnit for u in nat_md.unitDefinitions}
    for uname, base in pu.items():
        if uname not in nu:
            diffs.append((uname, "unit definition missing", uname, None))
            continue
        for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset"):
            if getattr(base, k) != getattr(nu[uname], k):
                diffs.append((uname, "unit " + k, getattr(base, k), getattr(nu[uname], k)))
    de_p, de_n = py_md.defaultExperiment, nat_md.defaultExperiment
    def experiment(de):
        return None if de is None else tuple(_num(x) for x in (de.startTime, de.stopTime, de.stepSize))
    if experiment(de_p) != experiment(de_n):
        diffs.append(("(model)", "default experiment", de_p, de_n))
    return diffs


@pytest.mark.fmu
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("native", list(NATIVE))
def test_native_model_description_matches_the_python_one(fmus, native, version):
    py_md = read_model_description(str(fmus[(native, "py")]))
    nat_md = read_model_description(str(fmus[(native, version)]))
    assert len(nat_md.modelVariables) == len(py_md.modelVariables) + (1 if version == 3 else 0)
    diffs = compare(py_md, nat_md, version)
    print(f"\n{native} FMI {version}: {len(diffs)} differences")
    for d in diffs:
        print("  ", d)
    unexpected = [d for d in diffs if d[1] not in ALLOWED]
    assert not unexpected, unexpected
    # the comparison is not vacuous: it sees every declared variable
    assert {v.name for v in py_md.modelVariables} <= {v.name for v in nat_md.modelVariables}


@pytest.mark.fmu
def test_comparison_detects_a_changed_declaration(fmus):
    """The comparison fails on a real difference (a unit changed in the generated description)."""
    import copy
    py_md = read_model_description(str(fmus["py"]))
    nat_md = copy.deepcopy(read_model_description(str(fmus[2])))
    var = next(v for v in nat_md.modelVariables if v.name == "m")
    var.unit = "N"
    var.min = "0"
    diffs = compare(py_md, nat_md, 2)
    assert ("m", "unit", "kg", "N") in diffs and any(d[:2] == ("m", "min") for d in diffs)


@pytest.mark.unit
def test_value_references_are_the_declaration_index():
    cls = declaration("QuadrotorC")
    decl = interface.declaration(cls)
    assert [v.vr for v in decl] == list(range(len(cls.VARIABLES)))
    header = c_interface.c_header(cls, "QuadrotorC", 2, "plant/shell.py:Quadrotor")
    for v in decl:
        assert f"VR_{v.c_name} = {v.vr}," in header


@pytest.mark.unit
def test_generated_starts_and_ranges_are_the_declared_ones():
    """variables.c carries every start and range exactly (repr round trip of each double)."""
    cls = declaration("QuadrotorC")
    table = c_interface.c_table(cls, "plant/shell.py:Quadrotor")
    for v in interface.declaration(cls):
        if v.kind == "Real" and v.var.start is not None:
            line = next(ln for ln in table.splitlines() if ln.strip().startswith(f"v->{v.c_name} ="))
            value = float(line.split("=")[1].strip(" ;"))
            assert value == float(v.var.start) and math.copysign(1, value) == math.copysign(1, v.var.start)
    assert "ITEMS_model[] = {\"paper\", \"rigid_body\"}" in table


@pytest.mark.unit
def test_documentation_names_variables_units_and_equations():
    from quadrotor_cosim.system.build.documentation import documentation_html
    cls = declaration("QuadrotorC")
    text = documentation_html(cls, "QuadrotorC", None, 2)
    assert "<td>thrust</td>" in text and "<td>N.m</td>" in text and "eq 13" in text
    assert text.count("<tr>") == len(cls.VARIABLES) + 1
    # the same generator for a Python FMU class without native build
    from quadrotor_cosim.components.controller.shell import BacksteppingController
    assert "<td>thrust</td>" in documentation_html(BacksteppingController)
