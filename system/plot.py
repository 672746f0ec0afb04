"""Figures of results: ours or another tool's, from CSV, MAT (Dymola/OpenModelica or plain) or HDF5.

examples:
    quadrotor-cosim run --stop-time 2 --out my_run
    quadrotor-cosim plot my_run/results.csv 'plant.x' 'plant.z' --out xz.png   # variables by name
    quadrotor-cosim plot my_run/results.csv 'filter.nis_*' --out nis.svg        # ... or by pattern
    quadrotor-cosim plot my_run/results.csv --figures --out my_figures          # the quadrotor figures
    quadrotor-cosim plot my_run/results.csv --animate --out my_figures          # the vehicle on its path
    quadrotor-cosim run hover --stop-time 1 --format mat --out my_mat
    quadrotor-cosim plot my_mat/results.mat 'plant.*' --out hover.png --list

Files are told apart by content: a CSV with a header line whose first column is time (ours,
FMPy's, OMSimulator's, libcosim's ``cosim`` observer files), a MAT file in the Dymola /
OpenModelica trajectory layout (``Aclass``, ``name``, ``dataInfo``, ``data_2``: what ``--format
mat``, Dymola and OpenModelica write) or a plain one (``--format mat5``, or any matrices with a
``time`` vector), an HDF5 file (``--format hdf5``, or any file of equally long 1-D datasets).
Variables: exact names, then patterns (``'plant.*'``), then names that end with the given one
(``plant.x`` finds OMSimulator's ``root.plant.x`` and cosim's ``plant.x [m]``). ``--list`` prints
the variables. ``--figures`` draws the quadrotor figures (paths, attitude, velocity, rotor speeds,
inputs, innovations) from whatever columns the file has, a system prefix stripped; ``--animate``
the vehicle on its path (MP4 where ffmpeg is present, else GIF). One figure per unit, one line
per variable, time in seconds.
Exit status 0; 2 for a file that cannot be read or a variable it does not hold (naming it).
"""
from __future__ import annotations

import argparse
import csv
import fnmatch
import re
import zipfile
from pathlib import Path

import numpy as np

from quadrotor_cosim.system import DISTRIBUTION
from quadrotor_cosim.system.engine import ConfigurationError, cli

_UNIT_IN_NAME = re.compile(r"^(.*?)\s*\[([^\]]*)\]$")    # cosim's "plant.x [m]"


def _clean(name: str) -> tuple[str, str]:
    m = _UNIT_IN_NAME.match(name.strip())
    return (m.group(1), m.group(2)) if m else (name.strip(), "")


def read_csv(path: Path):
    with open(path, newline="", encoding="utf-8") as fh:
        header = next(csv.reader(fh))
    names, units = zip(*(_clean(h) for h in header))
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as e:
        raise ConfigurationError(f"{path}: not a numeric CSV after its header line ({e})") from None
    units = dict(zip(names, units))
    sidecar = path.with_name(path.name.replace(".csv", ".units.json"))   # ours: results.units.json
    if sidecar.is_file():
        import json
        units.update(json.loads(sidecar.read_text()))
    return list(names), data, units


def _chars(m) -> list[str]:
    return ["".join(r).rstrip() for r in np.atleast_1d(m)]


def read_mat(path: Path):
    from scipy.io import loadmat
    try:
        m = loadmat(str(path), chars_as_strings=False)
    except Exception as e:   # scipy raises several kinds on a file that is not MAT
        raise ConfigurationError(f"{path}: not a MAT file scipy can read ({e})") from None
    if "Aclass" in m and "dataInfo" in m:   # the Dymola / OpenModelica trajectory layout
        trans = _chars(m["Aclass"])[3:4] == ["binTrans"]
        name, desc, info = m["name"], m.get("description"), m["dataInfo"]
        if trans:
            name, info = name.T, info.T
            desc = desc.T if desc is not None else None
        names = _chars(name)
        descs = _chars(desc) if desc is not None else [""] * len(names)
        blocks = {k: (m[k] if trans else m[k].T) for k in m if k.startswith("data_")}   # rows: variables
        time = blocks["data_2"][0] if "data_2" in blocks else blocks["data_1"][0]
        cols = []
        for i, _ in enumerate(names):
            block, col = int(info[i][0]), int(info[i][1])
            series = blocks.get(f"data_{block}") if block else None
            if block == 0:   # the abscissa
                values = time
            else:
                values = np.sign(col) * series[abs(col) - 1]
                if len(values) != len(time):   # data_1: start and stop values of parameters
                    values = np.full(len(time), values[0])
            cols.append(values)
        units = {n: (re.search(r"\[([^\]]*)\]\s*$", d).group(1) if re.search(r"\[([^\]]*)\]\s*$", d) else "")
                 for n, d in zip(names, descs)}
        return names, np.column_stack(cols), units
    if "names" in m and "data" in m:       # ours, --format mat5
        def text(x):
            return "".join(np.ravel(x).astype(str)).strip() if np.size(x) else ""
        names = [text(x) for x in np.ravel(m["names"])]
        units = [text(x) for x in np.ravel(m["units"])] if "units" in m else [""] * len(names)
        return names, np.asarray(m["data"], dtype=float), dict(zip(names, units))
    vectors = {k: np.ravel(v) for k, v in m.items() if not k.startswith("__") and isinstance(v, np.ndarray)
               and v.dtype.kind in "fiu" and min(v.shape) == 1}
    if "time" not in vectors:
        raise ConfigurationError(f"{path}: a MAT file with neither the Dymola/OpenModelica layout, nor names/data, "
                                 f"nor a 'time' vector (matrices: {', '.join(k for k in m if not k.startswith('__'))})")
    n = len(vectors["time"])
    names = ["time"] + [k for k, v in vectors.items() if k != "time" and len(v) == n]
    return names, np.column_stack([vectors[k] for k in names]), {}


def read_hdf5(path: Path):
    from quadrotor_cosim.system.cli import require
    missing = require("h5py")
    if missing:
        raise ConfigurationError(f"{path}: reading HDF5 needs h5py ({missing.split(': ', 1)[1]})")
    import h5py
    with h5py.File(path, "r") as f:
        if "results" in f and "data" in f["results"] and "names" in f["results"].attrs:   # ours
            g = f["results"]
            names = [str(x) for x in g.attrs["names"]]
            units = [str(x) for x in g.attrs.get("units", [""] * len(names))]
            return names, np.asarray(g["data"], dtype=float), dict(zip(names, units))
        found = {}
        f.visititems(lambda k, v: found.setdefault(k, v[()]) if isinstance(v, h5py.Dataset) and v.ndim == 1 else None)
    if not found:
        raise ConfigurationError(f"{path}: an HDF5 file without 1-D datasets")
    tkey = next((k for k in found if k.split("/")[-1].lower() == "time"), None)
    if tkey is None:
        raise ConfigurationError(f"{path}: an HDF5 file without a 'time' dataset")
    n = len(found[tkey])
    names = ["time"] + [k.replace("/", ".") for k, v in found.items() if k != tkey and len(v) == n]
    cols = [found[tkey]] + [v for k, v in found.items() if k != tkey and len(v) == n]
    return names, np.column_stack(cols).astype(float), {}


def read_results(path: str | Path):
    """(names, rows x columns, units by name) of a results file; time first."""
    path = Path(path)
    if not path.is_file():
        raise ConfigurationError(f"{path}: file not found (expected results as CSV, MAT or HDF5)")
    with open(path, "rb") as fh:
        head = fh.read(128)
    if head.startswith(b"\x89HDF"):
        names, data, units = read_hdf5(path)
    elif path.suffix.lower() == ".mat" or head[:4] == b"MATL" or b"Aclass" in head:
        names, data, units = read_mat(path)
    elif zipfile.is_zipfile(path):
        raise ConfigurationError(f"{path}: a zip archive (an FMU or SSP?), not results; run it first")
    else:
        names, data, units = read_csv(path)
    if data.size == 0 or data.shape[1] != len(names):
        raise ConfigurationError(f"{path}: no rows of {len(names)} values")
    names = ["time"] + list(names[1:])
    return names, data, units


def select(names: list[str], wanted: list[str], path) -> list[str]:
    """The columns for ``wanted``: exact names, patterns, then names ending in '.<wanted>'."""
    out = []
    for w in wanted:
        hits = [w] if w in names else [n for n in names if fnmatch.fnmatchcase(n, w)] or \
            [n for n in names if n.endswith("." + w)] or [n for n in names if fnmatch.fnmatchcase(n, "*." + w)]
        hits = [h for h in hits if h != "time"]
        if not hits:
            import difflib
            close = difflib.get_close_matches(w, names, n=3)
            raise ConfigurationError(f"{path}: no variable {w!r}" + (f"; did you mean {', '.join(close)}?" if close else
                                     f" (variables: {', '.join(names[1:13])}{', ...' if len(names) > 13 else ''})"))
        out += [h for h in hits if h not in out]
    return out


def strip_prefix(names: list[str], anchor: str = "plant.x") -> list[str]:
    """Another tool's column names without their system prefix (``root.plant.x`` -> ``plant.x``),
    found from a column that ends with ``anchor``; the names as they are when none does."""
    if anchor in names:
        return list(names)
    hit = next((n for n in names if n.endswith("." + anchor)), None)
    if hit is None:
        return list(names)
    prefix = hit[: -len(anchor)]
    return [n[len(prefix):] if n.startswith(prefix) else n for n in names]


def plot_variables(names, data, units, columns: list[str], out: Path, title: str = "") -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    groups: dict[str, list[str]] = {}
    for c in columns:
        groups.setdefault(units.get(c, "") or "", []).append(c)
    fig, axes = plt.subplots(len(groups), 1, figsize=(8, 2.4 * len(groups) + 0.6), sharex=True, squeeze=False)
    t = data[:, 0]
    for ax, (unit, cols) in zip(axes[:, 0], groups.items()):
        for c in cols:
            ax.plot(t, data[:, names.index(c)], lw=0.9, label=c)
        ax.set_ylabel(f"[{unit}]" if unit else "(no unit)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best", ncol=max(1, len(cols) // 8))
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=150 if out.suffix == ".png" else None)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    return cli.guarded(_main, argv)


def _main(argv) -> int:
    ap = argparse.ArgumentParser(prog=f"{DISTRIBUTION} plot", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", help="results file: CSV, MAT or HDF5 (ours or another tool's)")
    ap.add_argument("variables", nargs="*", help="names or patterns (default: every variable, at most 24)")
    ap.add_argument("--out", help="figure file (.png, .svg, .pdf; default plot.png), or the folder of --figures/--animate")
    ap.add_argument("--list", action="store_true", help="print the file's variables (and their units)")
    ap.add_argument("--figures", action="store_true", help="the quadrotor figures from the file's columns")
    ap.add_argument("--animate", action="store_true", help="an animation of the vehicle on its path (MP4 or GIF)")
    ap.add_argument("--figure-format", choices=("png", "svg", "pdf"), default="png", help="with --figures")
    ap.add_argument("--transient", type=float, default=10.0, help="with --figures: the transient marked [s] (default 10)")
    args = ap.parse_args(argv)
    names, data, units = read_results(args.results)
    if args.list:
        for n in names:
            print(f"{n} [{units.get(n, '')}]" if units.get(n) else n)
    if args.figures or args.animate:
        from quadrotor_cosim.system.quadrotor import animation, plots
        names = strip_prefix(names)
        out = Path(args.out or "figures")
        if out.suffix:
            raise ConfigurationError(f"--out {out}: --figures and --animate write into a folder, not a file")
        out.mkdir(parents=True, exist_ok=True)
        written = []
        if args.figures:
            written += plots.plot_data(names, data, out, None, args.figure_format, transient=args.transient)
        if args.animate:
            written.append(animation.animate(names, data, out).name)
        if not written:
            raise ConfigurationError(f"{args.results}: none of the quadrotor figures' columns (plant.x, ...) are in it "
                                     f"(variables: {', '.join(names[1:13])}); plot them by name instead")
        for w in written:
            print(f"written: {out / w}")
        return 0
    if args.list and not args.variables:
        return 0
    columns = select(names, args.variables, args.results) if args.variables else names[1:25]
    out = Path(args.out or "plot.png")
    if out.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise ConfigurationError(f"--out {out}: a figure file ends in .png, .svg or .pdf")
    plot_variables(names, data, units, columns, out, Path(args.results).name)
    print(f"written: {out} ({len(columns)} variables)")
    return 0


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    exit_process(main())
