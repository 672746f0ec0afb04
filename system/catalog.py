"""The scenarios, sweeps and tuning specs this package ships: list them, show one, copy one.

examples:
    quadrotor-cosim scenarios list                     # every shipped file, by kind, with its description
    quadrotor-cosim scenarios list --kind sweep
    quadrotor-cosim scenarios show hover               # the file's text
    quadrotor-cosim scenarios copy hover my_hover.toml # a copy to edit; it runs where it is written
    quadrotor-cosim run my_hover.toml --stop-time 1 --no-plots
    quadrotor-cosim scenarios copy seeds_and_scale my_sweep.toml --kind sweep

A shipped file is named by its name alone wherever a file is expected (``run hover``,
``sweep seeds_and_scale``, ``tune default``), and inside a scenario, sweep or tuning spec a bare
file name that is not beside the file names a shipped one (``extends = "default.toml"``,
``ssd = "quadrotor.ssd"``, ``scenario = "default"``). A copy keeps the text and comments of the
shipped file; a path into the package is written as such a bare name, so the copy runs in any
folder. An existing file is never overwritten (exit 2).
"""
from __future__ import annotations

import argparse
import re
from pathlib import Path

from quadrotor_cosim.system import DISTRIBUTION
from quadrotor_cosim.system.engine import ConfigurationError, cli
from quadrotor_cosim.system.project import SHIPPED, shipped_files

KINDS = tuple(SHIPPED)   # scenario, system, sweep, tuning
LISTED = ("scenario", "sweep", "tuning")


def _description(path: Path) -> str:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    if path.suffix != ".toml":
        return ""
    try:
        return str(tomllib.loads(path.read_text(encoding="utf-8")).get("description", ""))
    except (OSError, ValueError):
        return ""


def find(name: str, kind: str | None) -> tuple[str, Path]:
    """(kind, path) of a shipped file by name (with or without its suffix); the first kind in
    LISTED order that has it unless ``kind`` is given."""
    for k in ([kind] if kind else LISTED + ("system",)):
        files = shipped_files(k)
        for cand in (name, f"{name}.toml", f"{name}.ssd"):
            if cand in files:
                return k, files[cand]
    kinds = [kind] if kind else LISTED
    known = "; ".join(f"{k}: {', '.join(Path(n).stem for n in shipped_files(k))}" for k in kinds)
    raise ConfigurationError(f"no shipped {kind or 'file'} named {name!r} ({known})")


_QUOTED = re.compile(r'"([^"\n]+)"')


def portable_text(path: Path) -> str:
    """The file's text with every quoted path that points into the package (``../x/y.ssd``)
    written as the bare name that finds the same shipped file from any folder."""
    shipped = {p.resolve(): name for k in KINDS for name, p in shipped_files(k).items()}

    def bare(m):
        value = m.group(1)
        if "/" not in value:
            return m.group(0)
        target = (path.parent / value).resolve()
        return f'"{shipped[target]}"' if target in shipped else m.group(0)
    return _QUOTED.sub(bare, path.read_text(encoding="utf-8"))


def main(argv=None) -> int:
    return cli.guarded(_main, argv)


def _main(argv) -> int:
    ap = argparse.ArgumentParser(prog=f"{DISTRIBUTION} scenarios", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    ls = sub.add_parser("list", help="the shipped scenarios, sweeps and tuning specs")
    ls.add_argument("--kind", choices=KINDS, help="only this kind")
    sh = sub.add_parser("show", help="print a shipped file")
    sh.add_argument("name")
    sh.add_argument("--kind", choices=KINDS, help="the kind, where two kinds have the name (default: scenario first)")
    cp = sub.add_parser("copy", help="copy a shipped file to edit it (runs where it is written)")
    cp.add_argument("name")
    cp.add_argument("dest", nargs="?", help="file or existing folder (default: ./<name>.toml)")
    cp.add_argument("--kind", choices=KINDS, help="the kind, where two kinds have the name (default: scenario first)")
    args = ap.parse_args(argv)
    if args.cmd == "list":
        for kind in ([args.kind] if args.kind else LISTED):
            files = shipped_files(kind)
            print(f"{kind} ({len(files)}):")
            for name, path in files.items():
                text = _description(path)
                print(f"  {Path(name).stem:42s} {text[:100] + ('...' if len(text) > 100 else '')}".rstrip())
        return 0
    kind, path = find(args.name, args.kind)
    if args.cmd == "show":
        print(f"# {kind} {path.stem}: {path}")
        print(path.read_text(encoding="utf-8"), end="")
        return 0
    dest = Path(args.dest) if args.dest else Path(path.name)
    if dest.is_dir():
        dest = dest / path.name
    if dest.exists():
        raise ConfigurationError(f"{dest} exists; it is not overwritten (choose another name or remove it)")
    if not dest.parent.is_dir():
        raise ConfigurationError(f"{dest}: folder {dest.parent} does not exist")
    dest.write_text(portable_text(path), encoding="utf-8")
    print(f"{kind} {path.stem} copied to {dest}")
    return 0


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    exit_process(main())
