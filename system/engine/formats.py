"""Result formats beside results.csv: the units sidecar, MAT v5 and HDF5.

* ``results.units.json`` (always): ``{"time": "s", "tank.level": "m", ...}``, one entry per CSV
  column in column order, "" for a dimensionless column. A sidecar, not a second header line:
  pandas, numpy.loadtxt, fmpy.util.read_csv and spreadsheet importers all expect one header
  line, and the CSV stays byte-identical to the format before units existed (a rule of our own).
* ``--format mat``: ``results.mat`` in the result-file layout of Dymola and OpenModelica
  (MAT v4, transposed, ``Aclass`` = Atrajectory / 1.1 / "" / binTrans; ``name``,
  ``description``, ``dataInfo``; ``data_1`` the parameters at start and stop time, ``data_2`` the
  time series, time first), what Dymola, OpenModelica and DyMat read, and a plain MAT file
  for scipy.io.loadmat, MATLAB and Octave (docs/results.md says why this is the default).
* ``--format mat5``: ``results.mat`` (MAT v5, scipy.io.savemat) with plain variable matrices, the
  layout a MATLAB/Octave script indexes directly: ``data`` (rows x columns), ``names`` and
  ``units`` (cell arrays of the column names), and one vector per column under a MATLAB-safe
  name (``tank.level`` -> ``tank_level``, ``time``).
* ``--format hdf5``: ``results.h5`` (h5py, the optional extra ``hdf5``): one dataset per column
  under ``/results`` with ``unit`` attributes, plus ``/results/data`` and the names.

The CSV is always written (it is the stream that is never left half-written); MAT and HDF5 are
converted from it once it is published, so a failure there never loses the data.
"""
from __future__ import annotations

import csv
import re
from pathlib import Path
from typing import Optional

from .errors import ConfigurationError
from .paths import distribution
from .results import write_json

FORMATS = ("csv", "mat", "mat5", "hdf5")
EXTRAS = {"hdf5": ("h5py", "hdf5")}   # format: (module, extra of the distribution)


def check_format(fmt: str) -> None:
    """Refuse an unknown format or a missing optional package before anything runs."""
    if fmt not in FORMATS:
        raise ConfigurationError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if fmt in EXTRAS:
        module, extra = EXTRAS[fmt]
        try:
            __import__(module)
        except ImportError:
            raise ConfigurationError(f"--format {fmt} needs the package {module!r}: "
                                     f"pip install '{distribution()}[{extra}]'") from None


def column_units(resolved, columns: list[str]) -> dict[str, str]:
    """Unit of every recorded column: the FMU variable's unit, or for a column mapped from a
    swapped FMU (factor/offset into the contract) the SSD connector's unit of the contract name."""
    from .ssp import read_ssd
    units = {"time": "s"}
    probes = {p.column: p for p in (resolved.probes or [])}
    sd = None
    for col in columns:
        p = probes.get(col)
        comp, var = (p.component, p.variable) if p else col.split(".", 1)
        desc = resolved.descriptions.get(comp)
        unit = None
        mapped = p is not None and (p.factor != 1.0 or p.offset != 0.0 or col != f"{comp}.{var}")
        if mapped:
            sd = sd or read_ssd(resolved.scenario.ssd_path)
            con = sd.components.get(comp).connectors.get(col.split(".", 1)[1]) if comp in sd.components else None
            unit = con.unit if con is not None else None
        elif desc is not None and var in desc.vars:
            unit = desc.unit(desc.vars[var])
        units[col] = unit or ""
    return units


def write_units(out_dir: Path, units: dict[str, str], name: str = "results") -> Path:
    path = Path(out_dir) / f"{name}.units.json"
    write_json(path, units, sort_keys=False)   # in column order
    return path


def matlab_name(column: str, taken: set) -> str:
    """A MATLAB variable name for a column: letters, digits, '_', starting with a letter."""
    base = re.sub(r"\W", "_", column)
    if not re.match(r"[A-Za-z]", base):
        base = "v_" + base
    base = base[:63]
    name, k = base, 2
    while name in taken or name in ("data", "names", "units"):
        name = f"{base[:60]}_{k}"
        k += 1
    taken.add(name)
    return name


def _read(csv_path: Path):
    """(header, rows x columns) of a results CSV; the header read as RFC 4180 (a name may hold a
    quoted comma: results.csv_header)."""
    import numpy as np
    with open(csv_path, newline="") as fh:
        header = next(csv.reader(fh))
    data = np.loadtxt(csv_path, delimiter=",", skiprows=1, ndmin=2)
    return header, data.reshape(-1, len(header))


def write_mat(csv_path: Path, units: dict[str, str], mat_path: Optional[Path] = None) -> Path:
    import numpy as np
    from scipy.io import savemat
    header, data = _read(csv_path)
    mat_path = Path(mat_path or Path(csv_path).with_suffix(".mat"))
    taken: set = set()
    content = {"data": data,
               "names": np.array(header, dtype=object),
               "units": np.array([units.get(c, "") for c in header], dtype=object)}
    for j, col in enumerate(header):
        content[matlab_name(col, taken)] = data[:, j]
    tmp = mat_path.with_name(mat_path.name + ".part")
    with open(tmp, "wb") as fh:
        savemat(fh, content, format="5", do_compression=True, oned_as="column")
    tmp.replace(mat_path)
    return mat_path


def write_hdf5(csv_path: Path, units: dict[str, str], h5_path: Optional[Path] = None) -> Path:
    import h5py
    header, data = _read(csv_path)
    h5_path = Path(h5_path or Path(csv_path).with_suffix(".h5"))
    tmp = h5_path.with_name(h5_path.name + ".part")
    with h5py.File(tmp, "w") as f:
        g = f.create_group("results")
        g.create_dataset("data", data=data, compression="gzip")
        g.attrs["names"] = header
        g.attrs["units"] = [units.get(c, "") for c in header]
        for j, col in enumerate(header):
            ds = g.create_dataset(col, data=data[:, j], compression="gzip")
            ds.attrs["unit"] = units.get(col, "")
    tmp.replace(h5_path)
    return h5_path


def column_descriptions(resolved, columns: list[str]) -> dict[str, str]:
    """The description of every recorded column: its FMU variable's (for a mapped column, the
    variable it is read from), "" when the FMU gives none."""
    probes = {p.column: p for p in (resolved.probes or [])}
    out = {"time": "simulation time"}
    for col in columns:
        p = probes.get(col)
        comp, var = (p.component, p.variable) if p else col.split(".", 1)
        desc = resolved.descriptions.get(comp)
        v = desc.vars.get(var) if desc is not None else None
        out[col] = (v.description or "") if v is not None else ""
    return out


def numeric_parameters(resolved) -> list[tuple[str, float, str, str]]:
    """(component.parameter, value, description, unit) of every parameter the run used that has
    a number (Real, Integer, Boolean as 0/1, Enumeration as its item's value); Strings have none."""
    from .manifest import component_parameters
    out = []
    for cfg in resolved.components:
        desc = resolved.descriptions[cfg.name]
        for name, value in component_parameters(desc, cfg.parameters).items():
            var = desc.vars.get(name)
            if var is None or value is None:
                continue
            if var.type == "Enumeration":
                value = desc.enumeration_items(var).get(value, value) if isinstance(value, str) else value
            if var.type == "String" or isinstance(value, str):
                continue
            out.append((f"{cfg.name}.{name}", float(value), var.description or "", desc.unit(var) or ""))
    return out


def _v4_matrix(fh, name: str, mtype: int, mrows: int, ncols: int, payload: bytes = b"") -> None:
    """A MAT v4 matrix header (type = 1000 M + 100 O + 10 P + T; M 0: little-endian IEEE) and,
    when given, its column-major payload."""
    import numpy as np
    fh.write(np.array([mtype, mrows, ncols, 0, len(name) + 1], "<i4").tobytes())
    fh.write(name.encode("ascii") + b"\0")
    fh.write(payload)


def _v4_text(strings: list[str]) -> tuple[int, bytes]:
    """A transposed text matrix: one column per string, padded with spaces (as Dymola does;
    DyMat strips trailing spaces), UTF-8 bytes."""
    raw = [s.encode("utf-8") for s in strings]
    width = max([len(r) for r in raw] + [1])
    return width, b"".join(r.ljust(width, b" ") for r in raw)


def write_dsres(csv_path: Path, units: dict[str, str], descriptions: dict[str, str],
                parameters: list, mat_path: Optional[Path] = None, block_rows: int = 20000) -> Path:
    """results.mat in the Dymola/OpenModelica result-file layout (MAT v4, binTrans), the CSV's
    columns in data_2 read in blocks (flat memory), the parameters in data_1."""
    import numpy as np
    with open(csv_path, newline="") as fh:
        header = next(csv.reader(fh))
        rows = sum(1 for _ in fh)
    first = last = None
    mat_path = Path(mat_path or Path(csv_path).with_suffix(".mat"))
    tmp = mat_path.with_name(mat_path.name + ".part")

    def text(name, unit):
        return f"{name} [{unit}]" if unit else name
    names = header + [p[0] for p in parameters]
    descr = [text(descriptions.get(c, ""), units.get(c, "")) for c in header] + \
            [text(p[2], p[3]) for p in parameters]
    # dataInfo per variable: (block, column, 0 = linear interpolation, -1 = undefined outside
    # the time range); time is the abscissa (block 0, column 1), parameters in data_1
    info = [(0, 1, 0, -1)] + [(2, k + 2, 0, -1) for k in range(len(header) - 1)] + \
           [(1, k + 2, 0, 0) for k in range(len(parameters))]
    with open(tmp, "wb") as out:
        aclass = ["Atrajectory", "1.1", "", "binTrans"]   # binNormal rows, 11 wide (Dymola's)
        w = max(map(len, aclass))
        _v4_matrix(out, "Aclass", 51, 4, w,
                   bytes(ord(a.ljust(w)[j]) for j in range(w) for a in aclass))
        width, payload = _v4_text(names)
        _v4_matrix(out, "name", 51, width, len(names), payload)
        width, payload = _v4_text(descr)
        _v4_matrix(out, "description", 51, width, len(descr), payload)
        _v4_matrix(out, "dataInfo", 20, 4, len(info), np.array(info, "<i4").tobytes())
        d1_at = out.tell()              # data_1 rewritten once the first and last time are known
        _v4_matrix(out, "data_1", 0, 1 + len(parameters), 2,
                   np.zeros(2 * (1 + len(parameters)), "<f8").tobytes())
        _v4_matrix(out, "data_2", 0, len(header), rows)
        with open(csv_path, newline="") as fh:
            next(fh)
            while True:
                lines = [line for _, line in zip(range(block_rows), fh)]
                if not lines:
                    break
                block = np.loadtxt(lines, delimiter=",", ndmin=2, dtype="<f8")
                first = block[0, 0] if first is None else first
                last = block[-1, 0]
                out.write(block.tobytes())   # row-major rows = the transposed matrix's columns
        values = [p[1] for p in parameters]
        d1 = np.array([first if first is not None else 0.0] + values +
                      [last if last is not None else 0.0] + values, "<f8")
        out.seek(d1_at)
        _v4_matrix(out, "data_1", 0, 1 + len(parameters), 2, d1.tobytes())
    tmp.replace(mat_path)
    return mat_path


def convert(fmt: str, csv_path: Path, units: dict[str, str], resolved=None) -> Optional[Path]:
    """The extra file of ``fmt`` beside a published CSV (None for csv)."""
    if fmt == "mat":
        with open(csv_path, newline="") as fh:
            header = next(csv.reader(fh))
        return write_dsres(csv_path, units, column_descriptions(resolved, header[1:]) if resolved else {},
                           numeric_parameters(resolved) if resolved else [])
    if fmt == "mat5":
        return write_mat(csv_path, units)
    if fmt == "hdf5":
        return write_hdf5(csv_path, units)
    return None
