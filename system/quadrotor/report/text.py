"""report.md, section by section.

``SECTIONS`` is the report's order: each entry is a function of the report's ``Context`` that
returns its markdown lines. A new section (another vehicle, another study) is a function added
to that list; nothing else in the report changes.
"""
from __future__ import annotations

import datetime
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from quadrotor_cosim.system.project import ROOT
from quadrotor_cosim.system.quadrotor import statistics as st

from . import text_tables
from .claims import REASONS
from .experiments import EXPERIMENTS, completed, scenario_files
from .tables import ci_text, fmt, md_table
from .verdicts import short_measure


@dataclass
class Context:
    """What every section may use."""
    out: Path
    data: dict
    tables: dict
    stats: list
    figures: list
    args: Any
    seeds: list
    run_info: dict
    commit: str = "unknown"

    @property
    def n(self) -> int:
        return len(self.seeds)


def commit(exclude: Path | None = None) -> str:
    """The short commit of the tree, with '+ uncommitted changes' when tracked files differ from it
    (``exclude``: the report's own output folder, if inside the tree)."""
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, timeout=10).stdout.strip()
        if not head:
            return "unknown"
        cmd = ["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no", "--", "."]
        if exclude is not None:
            try:
                cmd.append(f":(exclude){Path(exclude).resolve().relative_to(ROOT.resolve()).as_posix()}")
            except ValueError:
                pass
        dirty = subprocess.run(cmd, capture_output=True, text=True, timeout=10).stdout.strip()
        return head + (" + uncommitted changes" if dirty else "")
    except Exception:
        return "unknown"


def shown_command(argv: list[str]) -> str:
    """The command as run, with a path of this machine shown relative to the tree (or by name)."""
    from quadrotor_cosim.system.tuning.report_section import shown_path
    words = [shown_path(Path(a), ROOT) if os.path.isabs(a) else a for a in argv]
    return " ".join(["python system/report.py", *words])


def header(c: Context) -> list[str]:
    args, seeds, run_info, n = c.args, c.seeds, c.run_info, c.n
    reuse = (f" The runs are those of an earlier call (`--reuse-runs`), made at commit "
             f"{run_info.get('commit', 'not recorded')}." if args.reuse_runs else "")
    return ["# Reproduction of the paper's Section 4\n",
            f"Command: `{shown_command(getattr(args, 'argv', []))}`. Commit: {c.commit}. Blocks: "
            f"{run_info.get('blocks', run_info['where'])}. Generated {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} "
            f"UTC.{reuse}\n",
            f"{len(scenario_files())} scenarios × {n} noise seed{'s' if n != 1 else ''} "
            f"({', '.join(map(str, seeds[:3]))}{', ...' if n > 3 else ''}) and the sensitivity grids' cells = "
            f"{run_info['runs']} runs on {run_info['where']} in {run_info['wall_s']:.0f} s wall (load average "
            f"{run_info['load'][0]:.1f} at the start, {run_info['load'][1]:.1f} at the end, on a machine of "
            f"{os.cpu_count()} cores: a timing under that load, not a clean figure; the runs' own CPU time was "
            f"{run_info['cpu_s_total']:.0f} s). "
            "Every number of ours below is measured in this run; "
            "the paper's are quoted from its Tables 3 and 4. Co-simulation at 0.01 s (Gauss-Seidel). "
            "Q = R = diag 1e-6 [1, 10, 1, 10, 1, 10, 0.1, 1, 0.1, 1, 0.1, 1] in the state order "
            "(docs/filter.md, 'Q/R order') except where the printed list is named. Tables give the mean "
            "over the seeds ± the half-width of its 95 % confidence interval (Student t).\n"]


def rule(c: Context) -> list[str]:
    L = ["## Verdict rule\n", st.VERDICT_RULE + "\n", "### Margins\n",
         "One practical-equivalence margin per kind of claim, each with its reason (our choices, not the paper's):\n"]
    seen = {}
    for e in c.stats:
        seen.setdefault((e["margin"]["text"], e["margin"]["why"]), []).append(e["id"])
    L.append(md_table(["claims", "margin", "why"], [[", ".join(ids), text, why] for (text, why), ids in seen.items()]))
    return L + [""]


def verdicts(c: Context) -> list[str]:
    L = ["## Verdicts\n"]
    for e in c.stats:
        reason = REASONS.get(e["id"])
        extra = f" Likely reason: {reason}." if reason and e["verdict"] in (st.NOT_REPRODUCED, st.PARTLY) else ""
        note = f" Note: {e['note']}." if e["note"] else ""
        L.append(f"- **{e['label']}** ({e['id']}): {e['claim']}. The paper: \"{e['paper']}\". "
                 f"{short_measure(e)}.{note}{extra}")
        if e["id"] in c.figures.get("claims", {}):
            L.append(f"\n  ![{e['id']}]({c.figures['claims'][e['id']]})\n")
    return L + [""]


def _rows(e: dict, part: dict, shown: str) -> list[list]:
    rows = []
    for q in part["quantities"]:
        rows.append([e["id"], q + shown, f"{e['sides'][0]}: {fmt(part['mean_a'][q], 4)}",
                     f"{e['sides'][1]}: {fmt(part['mean_b'][q], 4)}", fmt(part["mean_difference"][q], 3),
                     ci_text(part["ci95"][q], 3), f"±{fmt(part['margin_values'][q], 2)}", part["verdicts"][q]])
    return rows


def statistics(c: Context) -> list[str]:
    L = ["## Statistics per claim\n",
         f"a − b per seed, n = {c.n} seeds; 95 % CI of the mean difference (Student t on the paired "
         "differences); the margin in the quantity's unit. Units: estimation ×1e-4 (the normalised RMSE: 1), "
         "tracking m (psi rad), total variation N.m, peaks N / N.m. Rows marked 'beside' are the per-state or "
         "per-axis table of a claim tested on an aggregate: shown, not voted.\n"]
    rows = []
    for e in c.stats:
        rows += _rows(e, e, "")
        if e.get("breakdown"):
            rows += _rows(e, e["breakdown"], " (beside)")
    L.append(md_table(["claim", "quantity", "mean a", "mean b", "mean a − b", "95 % CI", "margin", "verdict"], rows))
    return L + [""]


def sensitivity(c: Context) -> list[str]:
    from .sensitivity_text import section
    return section(c.tables["sensitivity"])


def tuning(c: Context) -> list[str]:
    from quadrotor_cosim.system.tuning.report_section import section
    return section(getattr(c.args, "tuning", None), c.out, ROOT) + [""]


def vehicles(c: Context) -> list[str]:
    """The external vehicles' section (system/vehicles.py) where it was written beside this
    report (``--out DIR/vehicles``): its headline numbers and a link; else how to make it."""
    from quadrotor_cosim.system.quadrotor import vehicles as study
    return study.report_lines(c.out / "vehicles") + [""]


def figures(c: Context) -> list[str]:
    L = ["## Figures\n",
         f"Seed {c.seeds[0]}: the paths of both laws in 3D (Fig 3), their tracking errors and inputs (Figs 4-6 "
         "style), the estimation errors behind Tables 3 and 4; the per-claim figures are under 'Verdicts'.\n"]
    return L + [f"![{f}]({f})\n" for f in c.figures.get("overlays", [])]


def runs(c: Context) -> list[str]:
    L = ["## Runs\n",
         f"Each scenario ran with seeds {c.seeds[0]}..{c.seeds[-1]} on {c.run_info.get('where', '?')}; "
         "every run's metrics are in `runs/metrics.json`, the rows of the figures' runs in "
         "`runs/traces.npz` (`--reuse-runs` rebuilds the report from them).\n"]
    for exp, d in EXPERIMENTS.items():
        for var, fname in d.items():
            L.append(f"- {exp} / {var}: `scenarios/{fname}`: {completed(c.data, exp, var)} of {c.n} completed")
    errors = c.run_info.get("errors") or {}
    if errors:
        L.append("\nRuns that failed without metrics:\n")
        L += [f"- {rid}: {err}" for rid, err in sorted(errors.items())]
    return L


SECTIONS: list[Callable[[Context], list[str]]] = [
    header, rule, verdicts, statistics, text_tables.table3, text_tables.table4, text_tables.mass_error,
    text_tables.readings, text_tables.tracking, text_tables.remark7, sensitivity, tuning, vehicles, figures, runs]


def write_report(c: Context) -> Path:
    """report.md from every section of SECTIONS, in order (written atomically)."""
    lines = [line for section in SECTIONS for line in section(c)]
    path = c.out / "report.md"
    tmp = path.with_name("report.md.part")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)
    return path
