"""Build the project's FMUs from components/ (the command line of system/build).

examples:
    quadrotor-cosim build                      # build missing or stale FMUs
    quadrotor-cosim build --list               # every FMU: current, stale or not built, and what it packs
    quadrotor-cosim build --list --files Quadrotor   # ... and every file it is made from
    quadrotor-cosim build Quadrotor QuadrotorC_FMI3  # only these
    quadrotor-cosim build QuadrotorC_FMI3 --out dist --platform linux64   # into a folder of yours

--force rebuilds every FMU named (default: all). In a checkout the FMUs go to build/fmus/,
installed to the per-user cache (``quadrotor-cosim info`` names it); --out builds into a
folder of yours without a staleness check. Exit status: 0; 1 a
build failed; 2 bad input (an unknown model, a malformed component.toml or SOURCE_DATE_EPOCH).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from quadrotor_cosim.system.engine.packing import EpochError, source_date_epoch

from .declarations import DECLARATION, DeclarationError, discover, label
from .library import BUILD_DIR, ensure_built, read_manifest, state
from .native_fmu import PLATFORMS, build_native
from .python_fmu import build_python
from .toolchain import BuildError


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="quadrotor-cosim build", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--force", action="store_true", help="rebuild every FMU named (default: all)")
    ap.add_argument("--list", action="store_true", help="list FMUs, whether they are current, what they pack")
    ap.add_argument("--files", action="store_true", help="with --list: every file each FMU is made from")
    ap.add_argument("--out", metavar="DIR", help="build the named FMUs into DIR (always, not the build folder)")
    ap.add_argument("--platform", action="append", choices=sorted(PLATFORMS), default=None,
                    help="with --out: a platform to compile native FMUs for, repeatable (default: every available one)")
    ap.add_argument("names", nargs="*", help="model names to build (default: all)")
    args = ap.parse_args(argv)
    if (args.platform or args.out) and args.list:
        ap.error("--list takes no --out or --platform")
    if args.platform and not args.out:
        ap.error("--platform goes with --out")
    try:
        source_date_epoch()
        sources = discover()
    except (EpochError, DeclarationError) as e:
        print(f"build: {e}", file=sys.stderr)
        return 2
    unknown = [n for n in args.names if n not in sources]
    if unknown:
        print(f"build: no FMU named {', '.join(map(repr, unknown))} in any components/*/{DECLARATION} "
              f"(known: {', '.join(sorted(sources))})", file=sys.stderr)
        return 2
    if args.list:
        manifest = read_manifest()
        for name, src in sources.items():
            if args.names and name not in args.names:
                continue
            what = f"native FMI {src.fmi_version}.0" if src.native else \
                f"Python, packs {', '.join(p.name for p in src.packages)}"
            print(f"{name:28s} {state(src, manifest):9s} {src.declared:40s} {what}")
            if args.files:
                for f in src.files():
                    print(f"    {label(f)}")
        return 0
    if args.out:
        return _build_into(Path(args.out), [sources[n] for n in (args.names or sources)], args.platform)
    try:
        built = ensure_built(args.names or None, force=args.force, quiet=False, in_process=True)
    except SystemExit as e:
        print(f"build: {e}", file=sys.stderr)
        return 1
    for name, path in built.items():
        print(f"{name}: {path}")
    print(f"FMUs in {BUILD_DIR}")
    return 0


def _build_into(out: Path, selected: list, platforms) -> int:
    if out.exists() and not out.is_dir():
        print(f"build: --out {out} is a file, not a folder", file=sys.stderr)
        return 2
    for src in selected:
        try:
            if src.native:
                path = build_native(src, out / f"{src.name}.fmu", platforms)
            else:
                path = build_python(src, out / f"{src.name}.fmu")
        except (BuildError, DeclarationError) as e:
            print(f"build: {src.name}: {e}", file=sys.stderr)
            return 1
        print(f"{src.name}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
