"""Build every project FMU from source into ``build/fmus/``.

    python -m system.build            # build missing or stale FMUs
    python -m system.build --force    # rebuild all
    python -m system.build --list     # show FMUs, whether they are current, what they pack
    python -m system.build --list --files   # ... and every packed source file

An FMU script is any ``components/<name>/*_fmu.py``: one ``load(...)`` statement that returns
the FMU class from the component's ``shell`` module (components/common/entry.py says why); the
FMU is named after that class. The FMU packs ``components/__init__.py``,
``components/common/`` (the shared FMI code and the interface) and its own folder; a
component that imports another component package packs that one too (``--list`` shows it),
nothing else. The packed copy is renamed to a package unique to the FMU and its sources,
``qcosim_<model>_<digest[:8]>`` (``packed_package``), and every ``components.`` import in it
(and in the entry script) is rewritten to that name: FMUs sharing one interpreter, or a host
with its own ``components`` package, never see each other's code (docs/interoperability.md).
Installed, the package's sources name themselves ``quadrotor_cosim.components.…`` (rewritten
when the wheel is built, system/import_names.py); they are read back as the repository's text
(``source_text``) before the digest and the packing, so the FMU is the one a checkout builds. Studies that run several models live in ``studies/``, outside every FMU. An FMU is stale when the SHA-256 of
those sources (plus pythonfmu's version and this file) differs from the one
recorded beside it in ``build/fmus/manifest.json``. Every Python FMU packs
``documentation/index.html`` (components/native/documentation.py: its variables with units and the
paper equations of its class's ``EQUATIONS``).

Native FMUs: every model of ``components.native.models.MODELS`` as FMI 2.0 (``QuadrotorC``) and
FMI 3.0 (``QuadrotorC_FMI3``), built by ``components.native.build.build_native``; stale when its
``content_hash`` (every C source, generated text, flag and compiler name) changed.
"""
from __future__ import annotations

import argparse
import hashlib
import importlib
import importlib.util
import json
import os
import re
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMPONENTS = ROOT / "components"

def _build_dir() -> Path:
    """build/fmus/ of a source checkout; the per-user cache when installed (system/engine/paths.py)."""
    from system.engine import paths
    if paths.is_source_checkout(ROOT):
        return ROOT / "build" / "fmus"
    from system.project import DISTRIBUTION
    paths.configure(DISTRIBUTION)
    return paths.cache_root() / "fmus"


BUILD_DIR = _build_dir()
MANIFEST = "manifest.json"
DOCUMENTATION = COMPONENTS / "native" / "documentation.py"
PACKING = ROOT / "system" / "engine" / "packing.py"   # how the archive is written
_OWN_MODULES: list = []   # system/import_names.own_modules(ROOT), once
_RESTORED: dict = {}      # (path, sha256 of the installed text) -> the repository's text
_CLASS_RE = re.compile(r"^class (\w+)\(\s*Fmi2Slave\s*\)\s*:", re.M)
_ENTRY_RE = re.compile(r'^(\w+) = load\(__file__, globals\(\), "components\.\w+\.\w+", "\1"\)$', re.M)
_IMPORT_RE = re.compile(r"\bcomponents\.(\w+)")
_PACKED_SUFFIXES = (".py", ".txt", ".c", ".h", ".xml", ".json", ".toml")   # the files a digest covers


@dataclass
class FmuSource:
    name: str            # model name = FMU file stem
    script: Path
    packages: list[str]  # component packages packed into resources/components/
    native: bool = False  # a C FMU of components/native (MODELS)
    fmi_version: int = 2

    def files(self) -> list[Path]:
        if self.native:
            from components.native.build import source_files
            return sorted(set(source_files(self.name, self.fmi_version)))
        out = [COMPONENTS / "__init__.py"]
        for pkg in self.packages:   # os.walk: cheaper than pathlib's rglob and is_file
            found = []
            for folder, dirs, names in os.walk(COMPONENTS / pkg):
                dirs[:] = [d for d in dirs if d != "__pycache__"]
                found += [Path(folder, n) for n in names if n.endswith(_PACKED_SUFFIXES)]
            out += sorted(found)
        return out

    def _module(self):
        return importlib.import_module(f"components.{self.script.parent.name}.{self.script.stem}")

    def digest(self) -> str:
        if self.native:
            from components.native.build import content_hash
            return "native-" + content_hash(self.name, self.fmi_version)
        # the same inputs (paths, mtimes, sizes) give the same digest: computed once per process
        # (a run resolves every FMU; reading and hashing the sources cost 3-4 ms an FMU)
        from components.pyfmu import build as layer
        key = (self.name, _stats(self.files() + [Path(__file__), DOCUMENTATION, PACKING, layer.SOURCE,
                                                 Path(layer.__file__)]))
        if key not in _DIGESTS:
            if len(_DIGESTS) > 256:
                _DIGESTS.clear()
            _DIGESTS[key] = self._digest()
        return _DIGESTS[key]

    def _digest(self) -> str:
        import pythonfmu

        from components.pyfmu.build import signature
        h = hashlib.sha256()
        h.update(pythonfmu.__version__.encode())
        h.update(signature(source_bytes).encode())   # the FMI layer: its C source, flags, libpython
        h.update(source_bytes(Path(__file__)))
        h.update(source_bytes(DOCUMENTATION))   # documentation/index.html generator
        h.update(source_bytes(PACKING))
        for f in self.files():
            h.update(str(f.relative_to(ROOT)).encode())
            h.update(source_bytes(f))
        return h.hexdigest()


def _packages_for(component_dir: Path) -> list[str]:
    wanted = {"common", component_dir.name}
    todo = [component_dir.name, "common"]
    while todo:
        pkg = todo.pop()
        for f in (COMPONENTS / pkg).rglob("*.py"):
            for dep in _IMPORT_RE.findall(source_text(f)):
                if (COMPONENTS / dep).is_dir() and dep not in wanted:
                    wanted.add(dep)
                    todo.append(dep)
    return sorted(wanted)


_DISCOVERED: dict = {}   # sources' (path, mtime, size) -> discover() result, per process
_DIGESTS: dict = {}      # (model, its inputs' (path, mtime, size)) -> digest, per process


def _stats(files) -> tuple:
    return tuple((str(f), st.st_mtime_ns, st.st_size) for f in files for st in [os.stat(f)])


def _sources_signature() -> tuple:
    found = []
    for folder, dirs, names in os.walk(COMPONENTS):   # os.walk: pathlib's rglob cost 3 ms a call here
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        found += [os.path.join(folder, n) for n in names if n.endswith(".py")]
    return _stats(sorted(found))


def discover() -> dict[str, FmuSource]:
    """All FMU scripts under components/, keyed by model name (read again when a .py changed:
    the regex scan of every source cost 50 ms a call, and a run resolves a dozen FMUs)."""
    sig = _sources_signature()
    if sig not in _DISCOVERED:
        _DISCOVERED.clear()
        _DISCOVERED[sig] = _discover()
    return dict(_DISCOVERED[sig])


def _discover() -> dict[str, FmuSource]:
    found: dict[str, FmuSource] = {}
    stems: dict[str, Path] = {}
    for script in sorted(COMPONENTS.glob("*/*_fmu.py")):
        text = source_text(script)
        m = _ENTRY_RE.search(text) or _CLASS_RE.search(text)
        if not m:
            raise SystemExit(f"{script}: neither 'Name = load(__file__, globals(), \"components.<pkg>."
                             "<module>\", \"Name\")' (components/common/entry.py) nor "
                             "'class Name(Fmi2Slave):'; pythonfmu cannot load it")
        name = m.group(1)
        if name in found:
            raise SystemExit(f"{script}: model name {name} also defined in {found[name].script}")
        stem = script.stem
        if stem in stems:
            raise SystemExit(f"{script}: module stem {stem!r} also used by {stems[stem]} "
                             "(pythonfmu imports FMU scripts by stem; make it unique)")
        stems[stem] = script
        found[name] = FmuSource(name, script, _packages_for(script.parent))
    found.update(native_sources(found))
    return found


def native_sources(python: dict[str, FmuSource] | None = None) -> dict[str, FmuSource]:
    """The native FMUs of components/native/models.py: each model as FMI 2.0 and FMI 3.0."""
    from components.native.models import MODELS
    out = {}
    for model in MODELS.values():
        for version in (2, 3):
            name = model.identifier(version)
            if python and name in python:
                raise SystemExit(f"components/native/models.py: native model {name} also defined in "
                                 f"{python[name].script}")
            out[name] = FmuSource(name, model.adapter_dir(ROOT) / "adapter.c", [], native=True,
                                  fmi_version=version)
    return out


def _read_manifest() -> dict:
    path = BUILD_DIR / MANIFEST
    if path.is_file():
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:
            return {}
    return {}


def _write_manifest(data: dict) -> None:
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    tmp = BUILD_DIR / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True))
    os.replace(tmp, BUILD_DIR / MANIFEST)


def is_current(src: FmuSource, manifest: dict | None = None) -> bool:
    manifest = _read_manifest() if manifest is None else manifest
    fmu = BUILD_DIR / f"{src.name}.fmu"
    return fmu.is_file() and manifest.get(src.name) == src.digest()


def build_one(src: FmuSource, dest_dir: Path | None = None) -> Path:
    """Build one FMU into dest_dir (default build/fmus); the file appears only when complete."""
    from pythonfmu.builder import FmuBuilder
    if src.native:
        from components.native.build import BuildError, build_native
        dest_dir = Path(dest_dir) if dest_dir is not None else BUILD_DIR
        dest_dir.mkdir(parents=True, exist_ok=True)
        try:
            return build_native(src.name, src.fmi_version, dest_dir / f"{src.name}.fmu")
        except BuildError as e:
            raise SystemExit(f"{src.name}: {e}") from None

    if importlib.util.find_spec(src.script.stem) is not None and str(src.script.parent) not in sys.path:
        raise SystemExit(f"{src.script}: module stem {src.script.stem!r} shadows an importable module")
    dest_dir = Path(dest_dir) if dest_dir is not None else BUILD_DIR
    dest_dir.mkdir(parents=True, exist_ok=True)
    package = packed_package(src)
    with tempfile.TemporaryDirectory(prefix="qcosim_build_") as tmp:
        stage = Path(tmp) / package
        stage.mkdir()
        shutil.copy2(COMPONENTS / "__init__.py", stage / "__init__.py")
        for pkg in src.packages:
            shutil.copytree(COMPONENTS / pkg, stage / pkg,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        for f in stage.rglob("*.py"):
            f.write_bytes(rename_imports(source_text(f), package).encode("utf-8"))
        script = Path(tmp) / src.script.name    # the entry script, rewritten, beside its package
        script.write_bytes(rename_imports(source_text(src.script), package).encode("utf-8"))
        out_tmp = Path(tmp) / f"{src.name}.fmu"
        doc = Path(tmp) / "documentation"
        doc.mkdir()
        (doc / "index.html").write_text(_documentation(src), encoding="utf-8")
        try:
            FmuBuilder.build_FMU(script, dest=out_tmp, project_files=[stage], documentation_folder=doc)
        finally:   # the builder imported the staged copy: forget it (the folder goes away)
            for mod in [m for m in sys.modules if m == package or m.startswith(package + ".")
                        or m == script.stem]:
                del sys.modules[mod]
            if str(script.parent) in sys.path:
                sys.path.remove(str(script.parent))
        _install_layer(out_tmp, src.name)
        final = dest_dir / f"{src.name}.fmu"
        shutil.move(str(out_tmp), str(final) + ".part")
        os.replace(str(final) + ".part", final)
    return final


_LAYER_NOTE: list = []


def _install_layer(fmu: Path, identifier: str) -> None:
    """Replace pythonfmu's binaries in a freshly built Python FMU by our FMI layer
    (components/pyfmu, docs/python_fmus.md): ``binaries/linux64/<identifier>.so`` compiled
    against the running Python, and each module's bytecode beside it; pythonfmu's win64 DLL is
    dropped (a win64 host would need a Windows Python of the same minor version and our layer is
    not built for it). Without a C compiler pythonfmu's binaries stay, with a one-line note.
    With SOURCE_DATE_EPOCH the archive is written reproducibly (system/engine/packing.py): members
    in name order, that time in them and in generationDateAndTime."""
    import zipfile

    from components.pyfmu.build import compile_layer
    from system.engine.packing import ArchiveWriter, EpochError, generation_time, source_date_epoch
    layer, why = compile_layer()
    if layer is None and not _LAYER_NOTE:
        _LAYER_NOTE.append(why)
        print(f"note: Python FMUs keep pythonfmu's FMI binary ({why.splitlines()[0]})", file=sys.stderr)
    try:
        epoch = source_date_epoch()
    except EpochError as e:
        raise SystemExit(f"{fmu.name}: {e}") from None
    if layer is None and epoch is None:
        return
    tmp = fmu.with_suffix(".layer")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        out = ArchiveWriter(zout, epoch)
        infos = zin.infolist() if epoch is None else sorted(zin.infolist(), key=lambda i: i.filename)
        for info in infos:
            name = info.filename
            if layer is not None and (name.startswith("binaries/") or "/__pycache__/" in name):
                continue
            data = zin.read(name)
            if epoch is not None and name == "modelDescription.xml":   # pythonfmu wrote the build time
                data = re.sub(rb'generationDateAndTime="[^"]*"',
                              f'generationDateAndTime="{generation_time(epoch)}"'.encode(), data, count=1)
            out.add_bytes(name, data, like=info)
            if layer is not None and name.startswith("resources/") and name.endswith(".py"):
                out.add_bytes(_pyc_name(name), _checked_hash_pyc(data, name))
        if layer is not None:
            out.add_file(f"binaries/linux64/{identifier}.so", layer)
    os.replace(tmp, fmu)


def _pyc_name(member: str) -> str:
    """resources/a/b.py -> resources/a/__pycache__/b.cpython-311.pyc (the running Python's tag)."""
    folder, _, name = member.rpartition("/")
    return f"{folder}/__pycache__/{name[:-3]}.{sys.implementation.cache_tag}.pyc"


def _checked_hash_pyc(source: bytes, member: str) -> bytes:
    """The module's bytecode as a checked-hash .pyc (PEP 552): valid whatever the extracted file's
    mtime, checked against the source's hash on import, so a host does not compile the FMU's
    modules at every instantiation (72 modules for the six FMUs). Only with our layer,
    which is built for the running Python; another Python ignores the file (its tag or magic
    differs) and compiles from the source. The code's file name is the member's name: the import
    system replaces it by the extracted path."""
    import marshal
    code = compile(source, member, "exec", dont_inherit=True, optimize=0)
    flags = (0b11).to_bytes(4, "little")      # hash-based, checked
    return importlib.util.MAGIC_NUMBER + flags + importlib.util.source_hash(source) + marshal.dumps(code)


def packed_package(src: FmuSource) -> str:
    """The top-level package an FMU packs its code as: unique per model and source digest, so
    two FMUs (or two versions of one) in one interpreter never share a module."""
    return f"qcosim_{src.name.lower()}_{src.digest()[:8]}"


def rename_imports(text: str, package: str) -> str:
    """``components.x`` -> ``<package>.x`` and ``import components`` -> ``import <package>`` (the
    repository's text: ``source_text``)."""
    text = _IMPORT_RE.sub(lambda m: f"{package}.{m.group(1)}", text)
    return re.sub(r"^(\s*)import components\b", rf"\1import {package}", text, flags=re.M)


def source_text(path: Path) -> str:
    """A module's text as the repository has it: an installed copy names our packages
    ``quadrotor_cosim.…`` (system/import_names.py), which is undone here; a checkout's file is
    returned as it is (line ends kept)."""
    from system import import_names
    text = Path(path).read_bytes().decode("utf-8")
    if import_names.PACKAGE + "." not in text or _in_checkout(path):
        return text
    key = (str(path), hashlib.sha256(text.encode()).digest())
    if key not in _RESTORED:   # parsed once per process (a run asks for every FMU's digest)
        if not _OWN_MODULES:
            _OWN_MODULES.append(import_names.own_modules(ROOT))
        _RESTORED[key] = import_names.restore(text, _OWN_MODULES[0], str(path))
    return _RESTORED[key]


_CHECKOUT: list = []   # ROOT is a source checkout (its files are the repository's text), once


def _in_checkout(path) -> bool:
    """``path`` is a file of a source checkout: nothing was rewritten (only a wheel's modules are),
    so the text is returned without parsing it."""
    if not _CHECKOUT:
        from system.engine import paths
        _CHECKOUT.append(paths.is_source_checkout(ROOT))
    path = Path(path).resolve()
    return _CHECKOUT[0] and path.is_relative_to(ROOT) and not path.is_relative_to(ROOT / "build")  # build/lib: a wheel's


def source_bytes(path: Path) -> bytes:
    """``source_text`` of a module as UTF-8; any other file as it is."""
    path = Path(path)
    return source_text(path).encode("utf-8") if path.suffix == ".py" else path.read_bytes()


def _documentation(src: FmuSource) -> str:
    """documentation/index.html of a Python FMU: its variables, units and paper equations."""
    from components.native.documentation import documentation_html
    from system.engine import paths
    if paths.is_source_checkout(ROOT) and str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))   # the checkout's components.… (installed: quadrotor_cosim.…)
    if COMPONENTS in src.script.parents:
        module = src._module()
        return documentation_html(getattr(module, src.name), src.name, fmi_version=2)
    # a test fixture (build_fixture): its folder is on sys.path; not left imported, so the
    # builder imports the staged (renamed) script of the same stem afresh
    module = importlib.import_module(src.script.stem)
    try:
        return documentation_html(getattr(module, src.name), src.name, fmi_version=2)
    finally:
        sys.modules.pop(src.script.stem, None)


def ensure_built(names: list[str] | None = None, force: bool = False, quiet: bool = True,
                 in_process: bool = False) -> dict[str, Path]:
    """Build what is missing or stale; return model name -> FMU path.

    Builds run in a fresh Python process unless ``in_process``: a process that has already
    loaded FMUs holds their modules (``components.*``, the FMU scripts) in ``sys.modules``,
    and pythonfmu's builder would describe those instead of the sources on disk.
    """
    sources = discover()
    manifest = _read_manifest()
    selected = sources if names is None else {n: sources[n] for n in names if n in sources}
    stale = [n for n, src in selected.items() if force or not is_current(src, manifest)]
    if stale and not in_process:
        import subprocess
        cmd = [sys.executable, "-m", "system.build", *(["--force"] if force else []), *stale]
        env = dict(os.environ)
        from system.engine import paths
        if paths.is_source_checkout(ROOT):   # installed, quadrotor_cosim.… imports without a path
            env["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
        res = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        if res.returncode != 0:
            raise SystemExit(f"building {', '.join(stale)} failed:\n{res.stdout}{res.stderr}")
        if not quiet:
            print(res.stdout, end="")
        return {n: BUILD_DIR / f"{n}.fmu" for n in selected}
    out = {}
    for name, src in selected.items():
        if force or not is_current(src, manifest):
            if not quiet:
                print(f"building {name} from {src.script.relative_to(ROOT)}", flush=True)
            build_one(src)
            manifest[name] = src.digest()
            _write_manifest(manifest)
        out[name] = BUILD_DIR / f"{name}.fmu"
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--force", action="store_true", help="rebuild every FMU")
    ap.add_argument("--list", action="store_true", help="list FMUs, whether they are current, what they pack")
    ap.add_argument("--files", action="store_true", help="with --list: every source file each FMU packs")
    ap.add_argument("names", nargs="*", help="model names to build (default: all)")
    args = ap.parse_args(argv)
    from system.engine.packing import EpochError, source_date_epoch
    try:
        source_date_epoch()
    except EpochError as e:
        print(f"system.build: {e}", file=sys.stderr)
        return 2
    try:
        sources = discover()
    except SystemExit as e:     # a component script pythonfmu could not load: bad input
        print(f"system.build: {e}", file=sys.stderr)
        return 2
    unknown = [n for n in args.names if n not in sources]
    if unknown:
        print(f"system.build: no FMU named {', '.join(map(repr, unknown))} under components/ "
              f"(known: {', '.join(sorted(sources))})", file=sys.stderr)
        return 2
    if args.list:
        manifest = _read_manifest()
        for name, src in sources.items():
            state = "current" if is_current(src, manifest) else "stale"
            what = "native C" if src.native else f"packs {', '.join(src.packages)}"
            print(f"{name:22s} {state:8s} {src.script.relative_to(ROOT)}  {what}")
            if args.files:
                for f in src.files():
                    print(f"    {f.relative_to(ROOT)}")
        return 0
    built = ensure_built(args.names or None, force=args.force, quiet=False, in_process=True)
    for name, path in built.items():
        print(f"{name}: {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")   # cache when installed
    return 0



def build_fixture(script: Path, dest_dir: Path) -> Path:
    """Build a test-fixture FMU script (any folder); packs the component packages it imports."""
    text = Path(script).read_text()
    m = _CLASS_RE.search(text)
    if not m:
        raise SystemExit(f"{script}: no 'class X(Fmi2Slave):' line")
    if str(Path(script).parent) not in sys.path:
        sys.path.insert(0, str(Path(script).parent))
    packages = {"common"}
    for dep in _IMPORT_RE.findall(text):
        if (COMPONENTS / dep).is_dir():
            packages.update(_packages_for(COMPONENTS / dep))
    return build_one(FmuSource(m.group(1), Path(script), sorted(packages)), dest_dir)


if __name__ == "__main__":
    sys.exit(main())
