"""The text of benchmarks/results.md from what the full benchmark measured (bench_full.Measured):
the main table and its ratios, the end-to-end section, the per-call tables, the floor's per-core
table and --long's RSS. The format is that file's; a table's rows keep their labels, which
tests/test_benchmark.py and the docs quote."""
from __future__ import annotations

from quadrotor_cosim.benchmarks.bench_common import ROOT, fmt
from quadrotor_cosim.benchmarks.bench_end_to_end import end_to_end_lines
from quadrotor_cosim.benchmarks.bench_full import Measured
from quadrotor_cosim.system.project import resolve

# the main table: (label, key of the series); (i) follows the ratio lines
VARIANTS = [("(a) floor: model cores in one Python loop, no FMI", "a"),
            ("(a') floor redoing what the FMU shells redid in doStep before their caches (measure, posterior)",
             "a_shells"),
            ("(b) our master, Gauss-Seidel (null sink)", "b_gs"),
            ('(b) the same, the Python stepping loop (loop="python")', "b_gs_py"),
            ("(b') our master, Gauss-Seidel, Python FMUs with pythonfmu 0.7.0's binary (null sink)", "b_pf"),
            ("(b) our master, Jacobi (null sink)", "b_j"),
            ("(b) run_scenario, Gauss-Seidel (CSV + metrics, incl. setup)", "b_run"),
            ("(c) fmpy simulate_ssp (Jacobi, per-variable calls)", "c"),
            ("(d) libcosim simulate_until (Jacobi, no observer)", "d"),
            ("(e) our master, Gauss-Seidel, C plant (null sink)", "e"),
            ("(f) our master, Gauss-Seidel, every block native (null sink)", "f_gs"),
            ('(f) the same, the Python stepping loop (loop="python")', "f_gs_py"),
            ("(f) our master, Jacobi, every block native (null sink)", "f_j"),
            ("(g) libcosim simulate_until, every block native (Jacobi, no observer)", "g"),
            ("(h) fmpy simulate_ssp, every block native (Jacobi, per-variable calls)", "h"),
            ("(j) ECOS (ecospy), every block native (step(n) in one call, no observer)", "j"),
            ("(k) fmpy's container FMU, every block native (one doStep per step from Python)", "k")]
ISOLATED = ("(i) our master, Gauss-Seidel, every FMU isolated (null sink)", "i")
CORES = {"trajectory": "trajectory r(t)", "disturbance": "disturbance d(t), noise w, v",
         "sensor": "sensor measure", "filter": "filter update (posterior)", "controller": "controller compute",
         "plant": "plant RK4 step", "advance": "sensor commit, filter predict, controller advance, noise advance"}


def text(m: Measured) -> str:
    L = header(m) + main_table(m) + checks(m)
    if m.e2e is not None:
        L += ["", "End to end, full scenario (`--end-to-end` alone runs only this):", ""]
        L += end_to_end_lines(m.e2e)
    if m.rtf_rows:
        L += ["", "One core, full default scenario:", "", "| run | wall s | sim s / wall s |", "|---|---:|---:|"]
        L += [f"| {label} | {wall:.2f} | {rtf:.0f} |" for label, wall, rtf in m.rtf_rows]
    L += python_calls(m) + layer_calls(m) + native_calls(m) + floor_cores(m) + long_run(m)
    return "\n".join(L) + "\n"


def header(m: Measured) -> list[str]:
    scen, info, sc = m.scen, m.info, m.sc
    where = scen.relative_to(ROOT) if scen.is_absolute() and ROOT in scen.parents else scen
    return [f"# Benchmark: {scen.name} ({where})",
            "",
            f"Command: `{m.cmd.strip()}`  ",
            f"Date: {m.date}  ",
            f"Machine: nproc {info['nproc']}, {info['cpu']}, Python {info['python']}, fmpy {info['fmpy']}, "
            f"{info['platform']}  ",
            f"Run: {m.stop:g} s simulated at {sc.step:g} s ({round(m.stop / sc.step)} steps), median of {m.reps} "
            f"interleaved repeat(s), one process, one core.",
            "",
            f"Load average (1 min) before / after: {m.load0:.2f} / {m.load1:.2f} "
            "(the machine is shared; other processes' load inflates every figure).",
            ""]


def _row(m: Measured, label: str, key: str) -> str:
    v = m.med.get(key)
    if v is None:
        return f"| {label} | - | - | - | - |"
    return (f"| {label} | {fmt(v)} | {fmt(m.mins[key])} | {v / m.med['a']:.2f} | "
            f"{m.sc.step / (v * 1e-6):,.0f} |")


def main_table(m: Measured) -> list[str]:
    """The variants' µs per step, then the ratios the targets are stated in, then (i)."""
    from quadrotor_cosim.system.engine import cloop
    med, mins, R, a = m.med, m.mins, m.R, m.med["a"]
    last_gs = m.checks["last_gs"]
    L = ["| variant | µs / step (median) | min | ratio to (a) | sim s / wall s |", "|---|---:|---:|---:|---:|"]
    L += [_row(m, label, key) for label, key in VARIANTS]
    L.append("")
    L.append(f"Stepping loop: {'C (system/engine/cloop.py)' if cloop.RUNS['c'] else 'Python (no C loop here)'}; "
             "rows marked 'Python stepping loop' run the reference loop in the same repeats.  ")
    L.append(f"All-Python (b) over the no-FMI floor (a): {med['b_gs'] / a:.2f}x, minima {mins['b_gs'] / mins['a']:.2f}x "
             f"(target at most 2.0x); with the Python stepping loop {med['b_gs_py'] / a:.2f}x; "
             f"with pythonfmu's binary (b') {med['b_pf'] / a:.2f}x.  ")
    if "ratio_pf_b" in med:
        pf_check = m.checks.get("pf")
        L.append(f"pythonfmu's binary (b') over our FMI layer (b), Gauss-Seidel, ratio within each repeat: "
                 f"median {med['ratio_pf_b']:.2f}x (repeats: {', '.join(f'{x:.2f}' for x in R['ratio_pf_b'])}); "
                 f"last step's {len(last_gs)} recorded values "
                 f"{'bit-identical' if not pf_check else 'DIFFERENT in ' + ', '.join(pf_check[:6])}.  ")
    if "ratio_b_f" in med:
        rb = R["ratio_b_f"]
        L.append(f"All-Python (b) over all-native (f), Gauss-Seidel, ratio within each repeat: median "
                 f"{med['ratio_b_f']:.2f}x (repeats: {', '.join(f'{x:.2f}' for x in rb)}; target at least 4x).  ")
    if "native" in m.checks:
        native_check = m.checks["native"]
        L.append(f"Native check: the last step's {len(last_gs)} recorded values of (f) against (b): "
                 f"{'all bit-identical' if not native_check else 'DIFFERENT in ' + ', '.join(native_check[:6])}.  ")
    L.append(_row(m, *ISOLATED))
    L.append("")
    return L


def checks(m: Measured) -> list[str]:
    """The isolation cost, the floor's check, (c)'s step count and the notes."""
    med, mins, L = m.med, m.mins, []
    if "i" in med:
        n_fmus = len(resolve(m.sc).components)
        L.append(f"Isolation cost: (i) - (b) = {fmt(med['i'] - med['b_gs'])} µs per step for {n_fmus} isolated "
                 f"FMUs ({fmt((med['i'] - med['b_gs']) / n_fmus)} µs per FMU and step; minima: "
                 f"{fmt(mins['i'] - mins['b_gs'])} µs per step; every call is a round trip to another "
                 f"process, so it suffers most from a loaded machine); (i)'s last values "
                 f"{'equal' if not any(n.startswith('(i) MISMATCH') for n in m.notes) else 'DIFFER from'} (b)'s.  ")
    if m.checks.get("floor"):
        nc, bad = m.checks["floor"]
        L.append(f"Floor check: {nc} values of the last step of (a) and (a') compared with the master's Gauss-Seidel run, "
                 f"{'all bit-identical' if not bad else 'MISMATCH in ' + ', '.join(bad[:6])}.  ")
    if "c_steps" in med:
        L.append(f"(c) took {int(med['c_steps'])} steps for {m.stop:g} s (fmpy accumulates `time += step`); "
                 "it ignores the SSD's parameter bindings, so its FMUs run their defaults.  ")
    L += [f"{nt}  " for nt in m.notes]
    return L


def _cells(d: dict) -> tuple[str, str, str]:
    """doStep µs per call, setReal and getReal as calls per step × µs, of one FMU's timed calls."""
    def cell(kind):
        v = d.get(kind)
        return "-" if v is None else f"{v[0]:.0f} × {v[1]:.1f}"
    ds = d.get("do_step")
    return fmt(ds[1]) if ds else "-", cell("set_real"), cell("get_real")


def _calls_table(m: Measured, calls: dict) -> tuple[list[str], float]:
    L = ["| component | doStep µs/call | setReal calls/step × µs | getReal calls/step × µs | µs / step |",
         "|---|---:|---:|---:|---:|"]
    tot = 0.0
    for comp in m.order:
        d = calls.get(comp, {})
        s = sum(v[2] for v in d.values())
        tot += s
        L.append(f"| {comp} | {' | '.join(_cells(d))} | {fmt(s)} |")
    L.append(f"| all FMI calls | | | | {fmt(tot)} |")
    return L, tot


def python_calls(m: Measured) -> list[str]:
    return (["", "Time per FMI call (Gauss-Seidel, measured around each C call, minimum over the repeats; "
             "includes our FMI layer, components/pyfmu, and the FMU's Python):", ""]
            + _calls_table(m, m.calls)[0])


def layer_calls(m: Measured) -> list[str]:
    """Our FMI layer against pythonfmu's binary, per call kind and in raw calls."""
    L = ["", "Our FMI layer against pythonfmu 0.7.0's binary in the same FMUs (b'), µs per step of each "
         "call kind (calls per step × µs per call: ours / pythonfmu's):", "",
         "| component | doStep µs | setReal | getReal | µs / step ours | µs / step pythonfmu | pythonfmu / ours |",
         "|---|---:|---:|---:|---:|---:|---:|"]
    tot_pf = tot_ours = 0.0
    for comp in m.order:
        d, e = m.calls.get(comp, {}), m.calls_pf.get(comp, {})
        s_o, s_p = sum(v[2] for v in d.values()), sum(v[2] for v in e.values())
        tot_ours += s_o
        tot_pf += s_p

        def pair(kind, d=d, e=e):
            a_, b_ = d.get(kind), e.get(kind)
            if a_ is None or b_ is None:
                return "-"
            return f"{a_[0]:.0f} × {a_[1]:.1f} / {b_[1]:.1f}"
        L.append(f"| {comp} | {pair('do_step')} | {pair('set_real')} | {pair('get_real')} | {fmt(s_o)} | "
                 f"{fmt(s_p)} | {s_p / s_o if s_o else float('nan'):.2f} |")
    L.append(f"| all FMI calls | | | | {fmt(tot_ours)} | {fmt(tot_pf)} | "
             f"{tot_pf / tot_ours if tot_ours else float('nan'):.2f} |")
    lc_ours, lc_pf, call_get = m.lc_ours, m.lc_pf, m.call_get
    L.append("")
    L.append(f"The layer alone (a raw ctypes call into the Python plant FMU that recomputes nothing, fastest "
             f"batch of 100, minimum over the repeats): fmi2GetReal of 12 values {lc_ours[0]:.2f} µs with our "
             f"layer, {lc_pf[0]:.2f} µs with pythonfmu's ({lc_pf[0] / lc_ours[0]:.2f}x); fmi2SetReal of 4 "
             f"values {lc_ours[1]:.2f} µs against {lc_pf[1]:.2f} µs ({lc_pf[1] / lc_ours[1]:.2f}x). Both include "
             f"the ctypes call (about {call_get:.2f} µs into a native FMU, below); pythonfmu's calls the "
             f"shell's Python get_real/set_real ({lc_ours[2]:.2f} / {lc_ours[3]:.2f} µs called directly), ours "
             f"reads and writes the shell's values list in C (docs/python_fmus.md, fast paths): the layers' "
             f"own share is about {lc_ours[0] - call_get:.2f} µs (ours) and "
             f"{lc_pf[0] - lc_ours[2] - call_get:.2f} µs (pythonfmu's) per getReal.")
    return L


def native_calls(m: Measured) -> list[str]:
    """The all-native system's calls, and what a crossing from Python into C costs."""
    table, tot_nat = _calls_table(m, m.calls_nat)
    L = ["", "The same for the all-native system (f) (fmpy's ctypes call included):", ""] + table
    if "f_gs_py" in m.mins:   # the timed calls go through the Python loop (an instrumented master)
        L.append(f"| Python stepping loop outside the FMI calls: (f) Python loop's minimum minus the calls | | | | "
                 f"{fmt(m.mins['f_gs_py'] - tot_nat)} |")
    L.append("")
    n_calls = sum(v[0] for d in m.calls_nat.values() for v in d.values())
    call_get, call_step = m.call_get, m.call_step
    L.append(f"A raw ctypes call from Python into a native FMU, C work near zero (TrajectoryC, fastest "
             f"batch of 100 calls): fmi2GetReal of 12 values {call_get:.2f} µs, fmi2DoStep {call_step:.2f} "
             f"µs. The native system makes {n_calls:.0f} FMI calls per step: about "
             f"{n_calls * (call_get + call_step) / 2:.1f} µs/step is the price of crossing into C from "
             f"Python, the rest of the calls' {fmt(tot_nat)} µs is the models' C work and the timing "
             "wrapper, and the Python loop's own work between the calls (gathering inputs from the value "
             "table, the row, the bounds check) is the line above. The C stepping loop makes neither the "
             f"crossings nor that work: (f) with it, {fmt(m.mins.get('f_gs', float('nan')))} µs/step at its "
             "minimum, is the models' C work, the row and the null sink.")
    return L


def floor_cores(m: Measured) -> list[str]:
    return (["", "Floor, time per model core and step (timed loop, so slightly above (a); minimum over the "
             "repeats):", "", "| core | µs / step |", "|---|---:|"]
            + [f"| {CORES.get(k, k)} | {fmt(v)} |" for k, v in m.parts.items()])


def long_run(m: Measured) -> list[str]:
    long = m.long
    if not long:
        return []
    st = long.get("stream", {})
    return (["", f"Long run (`--long`): run_scenario of {m.long_time:g} s simulated ({long['steps']} steps, "
             f"results.csv {long['csv_mb']:.0f} MB) in a fresh process, {long['wall_s']:.0f} s wall.",
             "", "| simulated s | RSS MB |", "|---:|---:|"]
            + [f"| {t:g} | {mb:.1f} |" for t, mb in long["samples"]]
            + ["", f"Peak RSS while streaming (before metrics): {st.get('peak_mb', float('nan')):.0f} MB; "
               f"peak RSS of the whole run including metrics and plots (both stream results.csv): "
               f"{long['peak_mb']:.0f} MB."])
