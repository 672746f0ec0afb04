"""Tune scenario parameters (by default one law's Table 2 gains) by optimisation on Dask.

examples:
    quadrotor-cosim scenarios list --kind tuning       # the shipped tuning specs
    quadrotor-cosim scenarios copy default my_spec.toml --kind tuning
    quadrotor-cosim tune my_spec.toml --trials 2 --workers 1 --no-validate --native --out my_tuning
    quadrotor-cosim run my_tuning/best.toml --no-plots # the best candidate as a scenario
    quadrotor-cosim tune my_spec.toml --compare --trials 2 --workers 1 --no-validate --native --out both_laws

Several specs with --compare (e.g. the shipped default, normalised and pareto) make one study of
both laws each, then DIR/comparison.md, the fair comparison (docs/tuning.md, section 7).

The spec (TOML, docs/tuning.md) names a base scenario, the tuned parameters and bounds, the
objective, constraints, seeds and budget. Candidates are asked from an Optuna sampler (TPE or
CMA-ES for one objective, NSGA-II for two) in batches, run on every tuning seed on a Dask
LocalCluster (``--workers``, default 2) or an existing cluster (``--scheduler``), and told in
ask order. ``--native`` (or the spec's ``native = true``) runs every block as its native C
FMU (bit-identical, faster; built here before the cluster starts), ``--native-fmi 3`` the FMI
3.0 builds. The study lives in DIR/study.journal; ``--resume`` continues it (``--trials`` raises
the budget).

Output in DIR (default out/tuning/<spec name>): evaluations.csv, best.toml (a scenario overlay
with the spec's stop time: ``quadrotor-cosim run DIR/best.toml``), convergence.png, pareto.png and pareto.csv (two
objectives), validation.csv and validation.md (held-out seeds and validation scenarios, paired
95 % confidence intervals against the baseline). With --compare: DIR/<law>/ for each law and
DIR/comparison.md, DIR/comparison.csv; a two-objective spec adds DIR/fronts.md, fronts.csv,
fronts.png (hypervolume, tracking at matched smoothness). With several specs each study goes to
DIR/<spec name>/ and DIR/comparison.md compares them (system/tuning/summary.py): what holds in
every study, what depends on the objective, whether the tuned gains transfer.

Exit codes: 0 done, 1 no feasible candidate, 2 bad input (nothing written), 130 interrupted
(told candidates kept; continue with --resume).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path



def main(argv=None) -> int:
    """The command line under the one signal policy and exit-code rules (system/engine/cli.py)."""
    from quadrotor_cosim.system.engine import cli
    return cli.guarded(_main, argv)


def _parser() -> argparse.ArgumentParser:
    from quadrotor_cosim.system import DISTRIBUTION
    ap = argparse.ArgumentParser(prog=f"{DISTRIBUTION} tune", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", nargs="+", help="a shipped tuning spec's name (scenarios list --kind tuning) or a spec "
                                            "TOML file; several with --compare: one study each")
    ap.add_argument("--out", help="output folder (default out/tuning/<spec name>)")
    ap.add_argument("--compare", action="store_true",
                    help="tune both laws with the same spec and budget, then compare them")
    ap.add_argument("--resume", action="store_true", help="continue the study in DIR")
    ap.add_argument("--trials", type=int, help="number of candidates (default: the spec's)")
    ap.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    ap.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://HOST:PORT)")
    ap.add_argument("--no-validate", action="store_true", help="skip the validation runs")
    ap.add_argument("--native", action="store_true",
                    help="run every block that has a native build as its native FMU (<Model>C, FMI 2.0)")
    ap.add_argument("--native-fmi", type=int, choices=(2, 3), default=None,
                    help="with 3: the native FMI 3.0 builds (<Model>C_FMI3); implies --native")
    ap.add_argument("--python-blocks", action="store_true",
                    help="run the Python FMUs whatever the spec says")
    return ap


def _plan(args, native):
    """[(spec name, {law: spec}, {law: folder}, {law: resume?}, comparison folder)]; TuneError on bad input."""
    from quadrotor_cosim.system.tuning import adapter, study as study_mod
    from quadrotor_cosim.system.tuning.spec import TuneError, load_spec, with_law
    if len(args.spec) > 1 and not args.compare:
        raise TuneError("several specs need --compare (each is one study of both laws)")
    from quadrotor_cosim.system.engine import ConfigurationError
    from quadrotor_cosim.system.project import shipped_path
    plans = []
    for path in args.spec:
        try:
            spec_path = shipped_path("tuning", path)
        except ConfigurationError as e:
            raise TuneError(str(e)) from None
        base = load_spec(spec_path, native=native)   # builds missing FMUs before the cluster
        laws = list(adapter.LAWS) if args.compare else [base.law]
        root = Path(args.out) if args.out else adapter.OUT / "tuning" / base.name
        where = root / base.name if len(args.spec) > 1 else root
        dirs = {law: (where / law if args.compare else where) for law in laws}
        resume = {}
        for law, d in dirs.items():
            journal = d / study_mod.JOURNAL
            if journal.exists() and not args.resume:
                raise TuneError(f"{journal} exists: pass --resume to continue it, or choose another --out")
            if d.exists() and not d.is_dir():
                raise TuneError(f"{d}: not a folder (--out)")
            resume[law] = journal.exists()
        if args.resume and not any(resume.values()):   # --compare: a law not begun yet starts
            raise TuneError(f"{dirs[laws[0]] / study_mod.JOURNAL}: no study to resume")
        plans.append((base.name, {law: with_law(base, law) for law in laws}, dirs, resume, where))
    return plans


def _study(args, name, specs, dirs, resume, where, pool, trials):
    """One spec: each law prepared, tuned, validated; with --compare the comparison. Returns
    (all feasible?, a summary entry or None)."""
    from quadrotor_cosim.system.tuning import fronts, outputs, prepare, study as study_mod, summary, validate
    best, validated, studies, prepared = {}, {}, {}, {}
    for law, sp in specs.items():
        sp = prepared[law] = prepare.prepare(sp, pool)
        for line in prepare.describe(sp):
            print(line.lstrip("- "), file=sys.stderr)
        d = dirs[law]
        st = studies[law] = study_mod.run_study(sp, d, pool, trials, resume=resume[law],
                                                on_batch=lambda s, sp=sp, d=d: outputs.write_evaluations(s, sp, d))
        for f in outputs.write_all(st, sp, d):
            print(f"written: {f}")
        best[law] = outputs.best_trial(st, sp)
        if best[law] is None:
            print(f"[{law}] no feasible candidate in {trials} trials", file=sys.stderr)
            continue
        print(f"[{law}] best: trial {best[law].number}, scores {best[law].user_attrs['scores']}")
        if not args.no_validate:
            files, validated[law] = validate.validate(sp, best[law], pool, d)
            for f in files:
                print(f"written: {f}")
    ok = all(b is not None for b in best.values())
    entry = None
    if args.compare and ok:
        files, rows = validate.compare(prepared, best, pool, where, validated)
        if len(next(iter(prepared.values())).objectives) == 2:
            more, fr = fronts.compare(prepared, studies, pool, where)
            files += more
            entry = summary.pareto_study(name, prepared, fr)
        else:
            entry = summary.single_study(name, prepared, rows)
        for f in files:
            print(f"written: {f}")
    return ok, entry


def _main(argv) -> int:
    args = _parser().parse_args(argv)
    native = 0 if args.python_blocks else args.native_fmi or (2 if args.native else None)   # None: the spec's
    if args.workers < 1:
        print("error: --workers must be >= 1", file=sys.stderr)
        return 2
    if args.trials is not None and args.trials < 1:
        print("error: --trials must be >= 1", file=sys.stderr)
        return 2
    from quadrotor_cosim.system.cli import require
    missing = require("optuna", "dask.distributed", extra="tune")   # the extra that has both
    if missing:
        print(missing, file=sys.stderr)
        return 2
    from quadrotor_cosim.system.tuning import adapter, summary
    from quadrotor_cosim.system.tuning.spec import TuneError
    try:
        plans = _plan(args, native)
    except TuneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:   # the scheduler reached (or the cluster started) before anything is written
        pool = adapter.Pool(args.workers, args.scheduler)
    except adapter.EnsembleError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:   # an objective no run can compute: refused before the budget is spent
        from quadrotor_cosim.system.tuning.spec import check_computable
        for _, specs, _, _, _ in plans:
            for spec in specs.values():
                check_computable(spec, pool)
    except TuneError as e:
        pool.close()
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        pool.close()
        print("interrupted; nothing was written", file=sys.stderr)
        return 130
    try:
        for _, _, dirs, _, _ in plans:
            for d in dirs.values():
                d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        pool.close()
        print(f"error: cannot use the output folder (--out): {e}", file=sys.stderr)
        return 2
    all_ok, entries = True, []
    try:
        first = next(iter(plans[0][1].values()))
        print(f"candidates run on {pool.describe()} ({adapter.blocks_label(first.native)})", file=sys.stderr)
        for name, specs, dirs, resume, where in plans:
            trials = args.trials or next(iter(specs.values())).trials
            ok, entry = _study(args, name, specs, dirs, resume, where, pool, trials)
            all_ok = all_ok and ok
            entries += [entry] if entry else []
        if len(plans) > 1 and len(entries) == len(plans):
            root = Path(args.out) if args.out else adapter.OUT / "tuning" / plans[0][0]
            figs = [f"{e['name']}/fronts.png" for e in entries if e["kind"] == "pareto"]
            print(f"written: {summary.write(root, entries, list(adapter.LAWS), figs)}")
    except (TuneError, adapter.EnsembleError) as e:   # EnsembleError: the scheduler is unreachable
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; told candidates are kept in the study, continue with --resume",
              file=sys.stderr)
        return 130
    finally:
        pool.close()
    return 0 if all_ok else 1


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import cli as _cli, exit_process
    _cli.install_exit_guard()
    exit_process(main())
