"""``documentation/index.html`` of an FMU, generated from its Python declaration.

``documentation_html(fmu_class)`` serves native and Python FMUs alike: the variables with
causality, variability, type, unit, start, range and description, and the paper equations the
model implements (``equations=``, else the class's ``EQUATIONS``).
"""
from __future__ import annotations

import html
from typing import Optional

from .description import declaration, enum_start, step_size, stop_time


def _equations(fmu_class, equations: Optional[str]) -> str:
    """The paper equations: given, else the class's EQUATIONS (declarations.load_class copies a
    module-level EQUATIONS onto the class)."""
    return equations or getattr(fmu_class, "EQUATIONS", "") or ""


def documentation_html(fmu_class, model_name: Optional[str] = None, equations: Optional[str] = None,
                       fmi_version: Optional[int] = None, declared: str = "") -> str:
    name = model_name or fmu_class.__name__
    esc = html.escape
    rows = []
    for v in declaration(fmu_class):
        var = v.var
        start = ""
        if var.causality != "output" and var.start is not None:
            start = str(var.start)
            if v.kind == "Enumeration":
                start = f"{enum_start(var)} ({var.start})"
        kind = v.kind
        if v.kind == "Enumeration":
            kind += ": " + ", ".join(f"{k} {c}" for k, c in enumerate(var.choices, 1))
        rng = ""
        if var.min is not None or var.max is not None:
            rng = f"[{'' if var.min is None else var.min}, {'' if var.max is None else var.max}]"
        deps = ", ".join(var.depends) if var.causality == "output" else ""
        rows.append("<tr>" + "".join(f"<td>{esc(str(x))}</td>" for x in (
            v.vr, var.name, var.causality, v.variability, kind,
            var.unit if v.kind == "Real" else "", start, rng, deps, var.full_description())) + "</tr>")
    eq = _equations(fmu_class, equations)
    version = f"FMI {fmi_version}.0 co-simulation" if fmi_version else "FMI co-simulation"
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{esc(name)}</title>",
        "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
        "td,th{border:1px solid #999;padding:2px 6px;text-align:left;vertical-align:top}</style>",
        "</head><body>",
        f"<h1>{esc(name)}</h1>",
        f"<p>{esc(getattr(fmu_class, 'description', '') or '')}</p>",
        f"<p>{esc(version)}. Declared by <code>{esc(declared or fmu_class.__name__)}"
        "</code> (quadrotor-cosim); the paper is "
        "&ldquo;Bioinspired backstepping sliding mode control and adaptive sliding innovation filter "
        "of quadrotor unmanned aerial vehicles&rdquo;.</p>",
        f"<h2>Paper equations</h2><p>{esc(eq) if eq else 'not stated'}</p>",
        f"<h2>Default experiment</h2><p>start 0 s, stop {stop_time(fmu_class):g} s, "
        f"communication step {step_size(fmu_class):g} s.</p>",
        "<h2>Variables</h2>",
        "<p>Values are SI units on the wire. An output's <em>direct inputs</em> are the inputs it "
        "depends on within the same communication point.</p>",
        "<table><tr><th>vr</th><th>name</th><th>causality</th><th>variability</th><th>type</th>"
        "<th>unit</th><th>start</th><th>range</th><th>direct inputs</th><th>description</th></tr>",
        *rows,
        "</table>",
        "</body></html>",
        "",
    ])
