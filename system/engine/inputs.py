"""What a user hands the runner: a scenario (TOML), an .ssp archive or a single .fmu, told apart
by content (not by file name), and ``--set component.parameter=value`` typed by the FMU.

* zip with ``SystemStructure.ssd`` at its root: an SSP archive, every Real output recorded, run
  with the SSD's DefaultExperiment stop time (10 s when it has none: a rule of our own) at 0.01 s;
* zip with ``modelDescription.xml``: one FMU run alone with its DefaultExperiment (stopTime,
  stepSize), its inputs held at their start values, every Real output recorded, as FMPy's
  simulate_fmu does; without a DefaultExperiment 1 s (FMPy's default) at 0.01 s (ours);
* text that parses as TOML: a scenario;
* anything else: ConfigurationError (exit status 2) naming the file and what was expected.

An archive is extracted into a folder of the per-user cache (paths.cache_root, one per archive
content), and the scenario file describing it is written there, never beside the user's file.
The cache is verified (cache.py): the extraction records the archive's sha256 and every file's,
is checked before each use and made again when damaged, half-written or replaced; it is made
under a lock into a temporary folder and renamed into place (concurrent runs of one archive).
The results of an archive are the archive's: by its path (run.py), whatever its content now.
"""
from __future__ import annotations

import difflib
import hashlib
import os
import shutil
import zipfile
from pathlib import Path
from typing import Optional

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

from .errors import ConfigurationError
from .paths import check_path_text

FMU_STOP, FMU_STEP, SSP_STOP = 1.0, 0.01, 10.0   # defaults when a DefaultExperiment is silent (fmpy's)
KINDS = ("scenario", "ssp", "fmu")


EXPECTED = ("a scenario .toml, an .ssp, an .fmu, an .ssd, or a folder holding an unpacked SSP "
            "(SystemStructure.ssd) or FMU (modelDescription.xml)")


def _xml_root(path: Path) -> Optional[str]:
    """The local name of an XML file's root element, None when the file is not XML."""
    with open(path, "rb") as fh:
        head = fh.read(512).lstrip(b"\xef\xbb\xbf").lstrip()
    if not head.startswith(b"<"):
        return None
    from lxml import etree
    try:
        for _, el in etree.iterparse(str(path), events=("start",)):
            return etree.QName(el).localname
    except etree.XMLSyntaxError as e:
        raise ConfigurationError(f"{path}:{e.lineno}: malformed XML: {e.msg} (expected {EXPECTED})") from None
    return None


def kind_of(path: Path) -> str:
    """'scenario', 'ssp', 'fmu', 'ssd' (an SSD file) or 'fmu-folder' (an unpacked FMU) by content;
    ConfigurationError for anything else."""
    check_path_text(path, "input")
    path = Path(path)
    if path.is_dir():
        if (path / "SystemStructure.ssd").is_file():
            return "ssd"
        if (path / "modelDescription.xml").is_file():
            return "fmu-folder"
        raise ConfigurationError(f"{path}: a folder with neither SystemStructure.ssd (an unpacked SSP) nor "
                                 f"modelDescription.xml (an unpacked FMU) in it")
    if not path.is_file():
        raise ConfigurationError(f"{path}: file not found (expected {EXPECTED})")
    if zipfile.is_zipfile(path):
        try:
            with zipfile.ZipFile(path) as zf:
                names = set(zf.namelist())
        except (zipfile.BadZipFile, OSError) as e:
            raise ConfigurationError(f"{path}: unreadable zip archive ({e})") from None
        if "SystemStructure.ssd" in names:
            return "ssp"
        if "modelDescription.xml" in names:
            return "fmu"
        raise ConfigurationError(f"{path}: a zip archive with neither SystemStructure.ssd (SSP) nor "
                                 f"modelDescription.xml (FMU) at its root")
    if path.suffix.lower() == ".toml":   # the scenario loader names the byte or line that is wrong
        return "scenario"
    root = _xml_root(path)
    if root == "SystemStructureDescription":
        return "ssd"
    if root == "fmiModelDescription":
        return "fmu-folder"
    if root == "ParameterSet":
        raise ConfigurationError(f"{path}: an SSP parameter set (.ssv), not a system: name it in a "
                                 f"ParameterBinding (source=...) of the SSD and run the .ssd or the .ssp")
    if root is not None:
        raise ConfigurationError(f"{path}: an XML file whose root element is <{root}>, not an SSD "
                                 f"(SystemStructureDescription) or an FMU's modelDescription (expected {EXPECTED})")
    try:
        tomllib.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigurationError(f"{path}: not an SSP archive, an FMU or a scenario (not UTF-8 TOML text)") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigurationError(f"{path}: malformed TOML: {e} (and not an SSP archive or an FMU either)") from None
    return "scenario"


def _work_dir(path: Path, kind: str, digest: str) -> Path:
    """A cache folder per archive content for its extraction and generated scenario (``digest``:
    the file's sha256, or of a folder its files' names, sizes and times)."""
    from .paths import cache_root
    d = cache_root() / "inputs" / f"{path.stem}-{kind}-{digest[:16]}"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _extracted_ssp(path: Path, work: Path, digest: str) -> Path:
    """The archive's verified extraction in ``work/ssp`` (see the module docstring)."""
    import tempfile

    from . import cache
    from .archives import safe_extract
    folder = work / "ssp"
    if cache.tree_ok(folder, digest):
        return folder
    with cache.locked(work / ".lock"):
        if cache.tree_ok(folder, digest):          # another run made it meanwhile
            return folder
        cache.remove_dead(work, ".ssp.part-")
        tmp = Path(tempfile.mkdtemp(prefix=f".ssp.part-{os.getpid()}-", dir=work))
        try:
            safe_extract(path, tmp)
            cache.record_tree(tmp, digest)
            cache.replace_tree(tmp, folder)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return folder


def _write_if_changed(path: Path, data: bytes) -> None:
    """``path`` holds ``data`` afterwards (written to a temporary name and renamed)."""
    if path.is_file() and path.read_bytes() == data:
        return
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def scenario_for(path: Path) -> Path:
    """A scenario file for an .ssp or .fmu (the file itself for a scenario)."""
    from . import cache
    check_path_text(path, "input")
    path = Path(path).resolve()
    kind = kind_of(path)
    if kind == "scenario":
        return path
    if path.is_dir():
        listing = sorted((str(p.relative_to(path)), p.stat().st_size, p.stat().st_mtime_ns)
                         for p in path.rglob("*") if p.is_file())
        digest = hashlib.sha256(repr((str(path), listing)).encode()).hexdigest()
    else:
        digest = cache.file_sha256(path)
        if kind == "ssd":      # run in place: the folder it names its FMUs from is part of it
            digest = hashlib.sha256((digest + str(path)).encode()).hexdigest()
    work = _work_dir(path, kind, digest)
    lines = [f"description = {_toml_str(f'{path.name} run as handed over ({kind})')}"]
    if kind == "fmu-folder":   # an unpacked FMU: packed into the cache, then run as the .fmu
        folder = path if path.is_dir() else path.parent
        source = work / f"{folder.name or 'model'}.fmu"
        if not source.is_file():
            part = source.with_suffix(".fmu.part")
            with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
                for f in sorted(folder.rglob("*")):
                    if f.is_file():
                        zf.write(f, f.relative_to(folder).as_posix())
            part.replace(source)
        path, kind = source, "fmu"
    if kind == "ssd":          # an SSD file or an unpacked SSP: run in place
        from .ssp import SSDError, read_ssd
        ssd = path / "SystemStructure.ssd" if path.is_dir() else path
        try:
            sd = read_ssd(ssd)
        except SSDError as e:
            raise ConfigurationError(str(e)) from None
        lines += [f"ssd = {_toml_str(str(ssd))}", 'outputs = ["*.*"]',
                  f"stop_time = {float(sd.stop_time or SSP_STOP)!r}"]
        if sd.start_time:
            lines.append(f"start_time = {float(sd.start_time)!r}")
    elif kind == "ssp":
        from .archives import check_archive
        from .ssp import SSDError, read_ssd
        check_archive(path, "SSP archive")     # members, caps, CRC: before anything is extracted
        folder = _extracted_ssp(path, work, digest)
        try:
            sd = read_ssd(folder / "SystemStructure.ssd")
        except SSDError as e:
            raise ConfigurationError(f"{path}: {e}") from None
        lines += ['ssd = "ssp/SystemStructure.ssd"', 'outputs = ["*.*"]',
                  f"stop_time = {float(sd.stop_time or SSP_STOP)!r}"]
        if sd.start_time:      # the DefaultExperiment's start, as for an SSD run in place
            lines.append(f"start_time = {float(sd.start_time)!r}")
    else:
        from fmpy.model_description import read_model_description
        from .ssp import write_ssd
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as e:   # fmpy raises plain Exceptions on bad XML
            raise ConfigurationError(f"{path}: unreadable modelDescription.xml ({e})") from None
        if md.coSimulation is None:
            raise ConfigurationError(f"{path}: not a co-simulation FMU (no <CoSimulation> element)")
        de = md.defaultExperiment
        stop = float(de.stopTime) if de is not None and de.stopTime is not None else FMU_STOP
        step = float(de.stepSize) if de is not None and de.stepSize is not None else FMU_STEP
        name = md.modelName.replace(".", "_").replace(" ", "_") or "model"
        from .description import describe
        desc = describe(path, str(path))   # FMI 3.0 types as the engine reads them (Float32 a Real)
        fmi3 = desc.fmi_version == "3.0"   # its integers are recorded too (as doubles); arrays are not
        outs = [v.name for v in md.modelVariables if v.causality == "output" and v.name not in desc.arrays
                and (desc.vars[v.name].type == "Real" or (fmi3 and desc.vars[v.name].type == "Integer"))]
        source = path
        if path.suffix != ".fmu":            # SSD sources are told apart by their .fmu suffix
            source = work / f"{path.stem}.fmu"
            if not source.is_file() or cache.file_sha256(source) != digest:
                _write_if_changed(source, path.read_bytes())
        ssd = work / "SystemStructure.ssd"
        with cache.locked(work / ".lock"):
            tmp_ssd = work / f".SystemStructure.{os.getpid()}.part"
            write_ssd(tmp_ssd, name, [{"name": name, "source": str(source), "connectors": []}], [])
            _write_if_changed(ssd, tmp_ssd.read_bytes())
            tmp_ssd.unlink()
        lines += ['ssd = "SystemStructure.ssd"', f"stop_time = {stop!r}", f"step = {step!r}",
                  "outputs = [" + ", ".join(_toml_str(f"{name}.{o}") for o in outs) + "]"]
    scenario = work / f"{path.stem}.toml"
    with cache.locked(work / ".lock"):
        _write_if_changed(scenario, ("\n".join(lines) + "\n").encode("utf-8"))
    return scenario


# ----------------------------------------------------------------------------- --set
def parse_sets(items: list[str]) -> dict[str, dict[str, str]]:
    """['tank.area=2.5', ...] -> {'tank': {'area': '2.5'}} (texts, typed later)."""
    out: dict[str, dict[str, str]] = {}
    for item in items or []:
        left, eq, value = item.partition("=")
        comp, dot, name = left.strip().partition(".")
        if not eq or not dot or not comp or not name:
            raise ConfigurationError(f"--set {item!r}: expected component.parameter=value")
        out.setdefault(comp, {})[name.strip()] = value.strip()
    return out


def typed_value(desc, var, text: str, who: str):
    """A --set text as the FMU declares the variable: Real, Integer, Boolean, Enumeration item, String."""
    t = var.type
    try:
        if t == "Real":
            return float(text)
        if t == "Integer":
            return int(text)
    except ValueError:
        raise ConfigurationError(f"{who} = {text!r}: expected {'a number' if t == 'Real' else 'an integer'} "
                                 f"({t} in the FMU)") from None
    if t == "Boolean":
        if text.lower() in ("true", "1"):
            return True
        if text.lower() in ("false", "0"):
            return False
        raise ConfigurationError(f"{who} = {text!r}: expected true or false (Boolean in the FMU)")
    if t == "Enumeration":
        return int(text) if text.lstrip("-").isdigit() else text   # item name or value, checked later
    return text


def typed_sets(resolved, sets: dict[str, dict[str, str]]) -> dict[str, dict]:
    """--set texts typed by each FMU's declaration (a mapped contract name by its FMU variable)."""
    out: dict[str, dict] = {}
    for comp, params in sets.items():
        desc = resolved.descriptions.get(comp)
        if desc is None:
            raise ConfigurationError(f"--set {comp}.*: no component {comp!r} "
                                     f"(components: {', '.join(resolved.descriptions)})")
        for name, text in params.items():
            who = f"--set {comp}.{name}"
            vm = resolved.mappings.get(comp, {}).get(name)
            var = desc.vars.get(vm.name if vm is not None else name)
            if var is None:
                close = difflib.get_close_matches(name, list(desc.vars), n=3)
                hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
                raise ConfigurationError(f"{who}: component {comp} has no variable {name!r}{hint}")
            out.setdefault(comp, {})[name] = typed_value(desc, var, text, who)
    return out


def load(path: Optional[str], overrides: dict, sets: list[str], load_scenario, resolve):
    """A scenario of any accepted input with overrides and typed --set values (a Scenario)."""
    if path is not None:
        check_path_text(path, "input")
    src = Path(path).resolve() if path is not None else None
    sc_path = scenario_for(src) if src is not None else None
    sc = load_scenario(sc_path, overrides)
    parsed = parse_sets(sets)
    if parsed:
        typed = typed_sets(resolve(sc), parsed)
        sc = load_scenario(sc_path, {**overrides, "parameters": typed})
    if src is not None and sc_path != src:   # an .ssp or .fmu: its results are the archive's, by its path
        sc.source = src
    return sc
