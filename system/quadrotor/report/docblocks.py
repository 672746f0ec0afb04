"""The numbers of docs/filter.md and docs/controller.md that the report measures, as generated
blocks: ``python system/report.py --out docs/report --update-readme`` rewrites each block between
its markers from the report's tables (tables.json), and tests/test_report.py fails when a
committed block differs from what docs/report/tables.json gives. No number in those blocks is
typed by hand.
"""
from __future__ import annotations

from pathlib import Path

from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.system.quadrotor.paper import TABLE3 as PAPER_TABLE3
from quadrotor_cosim.system.quadrotor.paper import TABLE4 as PAPER_TABLE4

from .sensitivity_text import mass_section, table4_findings, table4_rows, xi_section
from .tables import fmt, md_table, pm
from .verdicts import ReportInputError

BEGIN = "<!-- generated: {doc}/{name} by `python system/report.py --out docs/report --update-readme` from docs/report/tables.json; do not edit -->"
END = "<!-- end of generated: {doc}/{name} -->"


def _source(t: dict) -> str:
    return (f"From the committed report (docs/report/report.md: {t['n_seeds']} noise seeds, mean ± 95 % "
            "half-width; ×1e-4).")


def filter_table3(t: dict) -> list[str]:
    t3 = t["table3"]
    return [_source(t), "", md_table(["state", "KF", "ASIF (variable boundary)", "ASIF (switching)", "paper (ASIF = KF)"],
                                     [[s, pm(t3["kf"][s]), pm(t3["asif"][s]), pm(t3["asif_switching"][s]),
                                       fmt(PAPER_TABLE3[s])] for s in STATES])]


def filter_table4(t: dict) -> list[str]:
    t4 = t["table4"]
    return [_source(t), "", md_table(["state", "KF", "ASIF (variable boundary)", "ASIF (switching)", "paper KF", "paper ASIF"],
                                     [[s, pm(t4["kf"][s]), pm(t4["asif"][s]), pm(t4["asif_switching"][s]),
                                       fmt(PAPER_TABLE4["kf"][s]), fmt(PAPER_TABLE4["asif"][s])] for s in STATES])]


def filter_gamma(t: dict) -> list[str]:
    t4 = t["sensitivity"]["table4"]
    from quadrotor_cosim.components.common.interface import RATE_STATES as RATES
    L = ["From the report's sensitivity grid (docs/report/report.md, 'Sensitivity'): velocity and rate RMSE "
         "×1e-4, ✓ within 10 % of the paper's number; the last column at noise only: states equal to the KF's to "
         "the paper's printed digit.", ""]
    for scale in (0.0, 2.0, 4.0):
        L += [f"**{'noise only (Table 3)' if scale == 0 else f'disturbances ×{scale:g}'}**", "",
              md_table(["filter", "γ", *RATES] + (["same as KF (states)"] if scale == 0 else []),
                       table4_rows(t4, scale)), ""]
    return L + table4_findings(t4)


def filter_mass(t: dict) -> list[str]:
    return mass_section(t["sensitivity"]["mass"])[1:]


def controller_readings(t: dict) -> list[str]:
    return xi_section(t["sensitivity"]["xi_d_dot"])[1:]


BLOCKS = {"filter.md": {"table3": filter_table3, "table4": filter_table4, "gamma": filter_gamma,
                        "mass": filter_mass},
          "controller.md": {"readings": controller_readings}}


def block(doc: str, name: str, tables: dict) -> str:
    return "\n".join(BLOCKS[doc][name](tables)).rstrip() + "\n"


def read_block(text: str, doc: str, name: str) -> str | None:
    b, e = BEGIN.format(doc=doc, name=name), END.format(doc=doc, name=name)
    i, j = text.find(b), text.find(e)
    return None if i < 0 or j < i else text[i + len(b) + 1:j]


def check(docs: Path) -> None:
    """Every block's markers are present (before anything is written)."""
    for doc, names in BLOCKS.items():
        text = (docs / doc).read_text()
        for name in names:
            if read_block(text, doc, name) is None:
                raise ReportInputError(f"{docs / doc}: the markers of the generated block {name!r} are missing "
                                       f"(expected {BEGIN.format(doc=doc, name=name)!r} and, after it, "
                                       f"{END.format(doc=doc, name=name)!r})")


def update(docs: Path, tables: dict) -> list[Path]:
    """Rewrite every block from ``tables``; the files that changed."""
    changed = []
    for doc, names in BLOCKS.items():
        path = docs / doc
        text = new = path.read_text()
        for name in names:
            b, e = BEGIN.format(doc=doc, name=name), END.format(doc=doc, name=name)
            i, j = new.find(b), new.find(e)
            new = new[:i + len(b)] + "\n" + block(doc, name, tables) + new[j:]
        if new != text:
            tmp = path.with_name(path.name + ".part")
            tmp.write_text(new)
            tmp.replace(path)
            changed.append(path)
    return changed
