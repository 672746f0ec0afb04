"""Tune scenario parameters (by default one law's Table 2 gains) by optimisation on Dask.

examples:
    quadrotor-cosim scenarios list --kind tuning       # the shipped tuning specs
    quadrotor-cosim scenarios copy default my_spec.toml --kind tuning
    quadrotor-cosim tune my_spec.toml --trials 2 --workers 1 --no-validate --out my_tuning
    quadrotor-cosim run my_tuning/best.toml --no-plots # the best candidate as a scenario
    quadrotor-cosim tune my_spec.toml --compare --trials 2 --workers 1 --no-validate --out both_laws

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
DIR/comparison.md, DIR/comparison.csv.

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


def _main(argv) -> int:
    from quadrotor_cosim.system import DISTRIBUTION
    ap = argparse.ArgumentParser(prog=f"{DISTRIBUTION} tune", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", help="a shipped tuning spec's name (scenarios list --kind tuning) or a spec TOML file")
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
    args = ap.parse_args(argv)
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
    from quadrotor_cosim.system.tuning import adapter, outputs, study as study_mod, validate
    from quadrotor_cosim.system.engine import ConfigurationError
    from quadrotor_cosim.system.tuning.spec import TuneError, load_spec, with_law

    try:
        from quadrotor_cosim.system.project import shipped_path
        try:
            spec_path = shipped_path("tuning", args.spec)
        except ConfigurationError as e:
            raise TuneError(str(e)) from None
        base = load_spec(spec_path, native=native)   # builds missing FMUs before the cluster
        laws = list(adapter.LAWS) if args.compare else [base.law]
        specs = {law: with_law(base, law) for law in laws}
        out = Path(args.out) if args.out else adapter.OUT / "tuning" / base.name
        dirs = {law: (out / law if args.compare else out) for law in laws}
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
    except TuneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    trials = args.trials or base.trials
    for law, d in dirs.items():
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            print(f"error: cannot use {d} as the output folder (--out): {e}", file=sys.stderr)
            return 2
    pool = None
    best, validated = {}, {}
    try:
        pool = adapter.Pool(args.workers, args.scheduler)
        print(f"candidates run on {pool.describe()} ({adapter.blocks_label(base.native)})", file=sys.stderr)
        for law in laws:
            sp, d = specs[law], dirs[law]
            st = study_mod.run_study(sp, d, pool, trials, resume=resume[law],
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
        if args.compare and all(best.get(law) is not None for law in laws):
            for f in validate.compare(specs, best, pool, out, validated):
                print(f"written: {f}")
    except (TuneError, adapter.EnsembleError) as e:   # EnsembleError: the scheduler is unreachable
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; told candidates are kept in the study, continue with --resume",
              file=sys.stderr)
        return 130
    finally:
        if pool is not None:
            pool.close()
    return 0 if all(b is not None for b in best.values()) and len(best) == len(laws) else 1


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    exit_process(main())
