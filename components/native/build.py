"""Build a native FMU (FMI 2.0 or 3.0) from its Python declaration, adapter and C core.

    python -m components.native.build QuadrotorC --fmi 2 OUT.fmu
    python -m components.native.build QuadrotorC --fmi 3 OUT.fmu [--platform linux64 --platform win64]

``build_native(model, fmi_version, dest, platforms=None)`` generates modelDescription.xml and
variables.h/.c from the declaration (components/native/interface.py), compiles the glue, the
adapter and the core with the system C compiler (``CC`` overrides ``cc``) for linux64 and, when
``x86_64-w64-mingw32-gcc`` is on PATH (``MINGW_CC`` overrides), for win64 into the same FMU;
packs ``sources/`` (every C file and header, ``buildDescription.xml`` for FMI 3.0, so that
``fmpy compile`` rebuilds it), ``documentation/index.html`` and ``resources/<id>.txt``. The
file appears only when complete (written beside ``dest`` and renamed).

Compiler flags: ``-O2 -ffp-contract=off -fno-builtin-sin -fno-builtin-cos``, never
``-ffast-math``: the C arithmetic must round exactly as Python's float arithmetic does (no
re-association, no fused multiply-add), and sin/cos must be the libm functions Python's
``math`` calls (GCC would otherwise merge a sin/cos pair into one ``sincos`` call).

``content_hash(model, fmi_version)``: SHA-256 of everything the FMU is made from (for staleness).

Configured builds (``configuration=interface.Configuration(...)``): the same FMU with some start
values replaced by a scenario's parameter values (docs/native.md, "Configured FMUs");
``build_configured`` keeps them in a cache folder named by their content hash.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from components.native import interface
from components.native.models import MODELS, NativeModel, lookup

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
GLUE = ("native.h", "native.c")
GLUE_BY_VERSION = {2: "fmi2Functions.c", 3: "fmi3Functions.c"}
FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
CFLAGS = ["-shared", "-O2", "-ffp-contract=off", "-fno-builtin-sin", "-fno-builtin-cos", "-std=c99",
          "-Wall", "-Wextra"]
PLATFORMS = {  # our name -> (FMI 2.0 folder, FMI 3.0 folder, suffix)
    "linux64": ("linux64", "x86_64-linux", ".so"),
    "win64": ("win64", "x86_64-windows", ".dll"),
}
MINGW = "x86_64-w64-mingw32-gcc"


class BuildError(RuntimeError):
    """A native FMU could not be built (message says which file or tool)."""


def fmi_headers() -> Path:
    """fmpy's copy of the FMI 2.0/3.0 standard headers (BSD licence, Modelica Association)."""
    import fmpy
    inc = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (inc / "fmi2Functions.h").is_file() or not (inc / "fmi3Functions.h").is_file():
        raise BuildError(f"FMI headers not found in fmpy's c-code folder ({inc.name})")
    return inc


def _model(model) -> NativeModel:
    if isinstance(model, NativeModel):
        return model
    try:
        return lookup(model)[0]
    except KeyError:
        raise BuildError(f"unknown native model {model!r} (known: {', '.join(MODELS)})") from None


def source_files(model, fmi_version: int) -> list[Path]:
    """Every file on disk the FMU is made from (C sources, declaration, generators)."""
    m = _model(model)
    adapter = m.adapter_dir(ROOT)
    # from the module name, not sys.modules: a process that ran a pythonfmu FMU may have
    # imported the declaration from that FMU's extraction folder
    module = m.declaration.partition(":")[0]
    decl_mod = ROOT.joinpath(*module.split(".")).with_suffix(".py")
    if not decl_mod.is_file():  # a declaration outside the repository's packages (tests)
        import importlib.util
        decl_mod = Path(importlib.util.find_spec(module).origin).resolve()
    files = [HERE / f for f in GLUE] + [HERE / GLUE_BY_VERSION[fmi_version]]
    files += [adapter / "adapter.h", adapter / "adapter.c"] + [ROOT / f for f in m.core]
    files += [HERE / "interface.py", HERE / "documentation.py", HERE / "models.py", Path(__file__).resolve(),
              ROOT / "system" / "engine" / "packing.py"]
    # the declaration: its package's modules (names, defaults) and components/common
    files += sorted(decl_mod.parent.glob("*.py")) + sorted((ROOT / "components" / "common").glob("*.py"))
    return files


def _generated(m: NativeModel, fmi_version: int, c_files: list[str],
               configuration: interface.Configuration | None = None) -> dict[str, str]:
    cls = interface.python_class(m.declaration)
    if configuration is not None:
        cls = interface.configure(cls, configuration)
    ident = m.identifier(fmi_version)
    out = {
        "sources/variables.h": interface.c_header(cls, ident, fmi_version),
        "sources/variables.c": interface.c_table(cls, ident),
    }
    if fmi_version == 2:
        out["modelDescription.xml"] = interface.model_description_fmi2(cls, ident, c_files)
    else:
        out["modelDescription.xml"] = interface.model_description_fmi3(cls, ident)
        out["sources/buildDescription.xml"] = interface.build_description_fmi3(ident, c_files)
    from components.native.documentation import documentation_html
    out["documentation/index.html"] = documentation_html(cls, ident, m.equations, fmi_version)
    return out


def _stage_sources(m: NativeModel, fmi_version: int) -> dict[str, Path]:
    """archive name -> file on disk, for every hand-written file under sources/."""
    adapter = m.adapter_dir(ROOT)
    files = {f"sources/{f}": HERE / f for f in GLUE}
    files[f"sources/{GLUE_BY_VERSION[fmi_version]}"] = HERE / GLUE_BY_VERSION[fmi_version]
    files["sources/adapter.h"] = adapter / "adapter.h"
    files["sources/adapter.c"] = adapter / "adapter.c"
    for f in m.core:
        name = f"sources/{Path(f).name}"
        if name in files:
            raise BuildError(f"{m.name}: core file {f} clashes with {files[name].name} in sources/")
        files[name] = ROOT / f
    inc = fmi_headers()
    for h in FMI_HEADERS[fmi_version]:
        files[f"sources/{h}"] = inc / h
    return files


def _c_files(staged: dict[str, Path]) -> list[str]:
    names = [Path(a).name for a in staged if a.endswith(".c")] + ["variables.c"]
    return sorted(set(names))


_HASHES: dict = {}   # the inputs' (path, mtime, size), flags, compilers, configuration -> hash


def content_hash(model, fmi_version: int, configuration: interface.Configuration | None = None) -> str:
    """SHA-256 of the FMU's inputs: sources, generated texts, flags and compilers' names (and
    the configuration of a configured build). Once per process for the same inputs on disk
    (generating the texts cost about 17 ms an FMU, and a run resolves every FMU)."""
    m = _model(model)
    staged = _stage_sources(m, fmi_version)
    files = sorted(set(staged.values()) | set(source_files(m, fmi_version)))
    key = (str(m), fmi_version, repr(configuration), tuple(CFLAGS), os.environ.get("CC", "cc"), _mingw(),
           tuple((str(f), st.st_mtime_ns, st.st_size) for f in files for st in [f.stat()]))
    if key not in _HASHES:
        if len(_HASHES) > 256:
            _HASHES.clear()
        _HASHES[key] = _content_hash(m, fmi_version, staged, configuration)
    return _HASHES[key]


def _repository_bytes(path: Path) -> bytes:
    """A file's bytes as the repository has them: an installed package's modules name our packages
    ``quadrotor_cosim.…`` (system/import_names.py), undone here so an installed build hashes as a
    checkout's does."""
    if path.suffix != ".py":
        return path.read_bytes()
    from system.build import source_bytes
    return source_bytes(path)


def _repository_model(m: NativeModel) -> NativeModel:
    """The model with its declaration named as in the repository (see _repository_bytes)."""
    from system.import_names import PACKAGE
    prefix = PACKAGE + "."
    if m.declaration.startswith(prefix):
        return dataclasses.replace(m, declaration=m.declaration[len(prefix):])
    return m


def _content_hash(m, fmi_version: int, staged: dict, configuration) -> str:
    h = hashlib.sha256()
    h.update(f"{_repository_model(m)}|{fmi_version}|{CFLAGS}|{os.environ.get('CC', 'cc')}|{_mingw() or ''}".encode())
    if configuration is not None:
        h.update(repr(configuration).encode())
    for name, path in sorted(staged.items()):
        h.update(name.encode())
        h.update(path.read_bytes())
    for name, text in sorted(_generated(m, fmi_version, _c_files(staged), configuration).items()):
        h.update(name.encode())
        h.update(text.encode())
    for path in source_files(m, fmi_version):  # the generators themselves
        h.update(_repository_bytes(path))
    return h.hexdigest()


def _mingw() -> str | None:
    cc = os.environ.get("MINGW_CC", MINGW)
    return cc if shutil.which(shlex.split(cc)[0]) else None


def available_platforms() -> list[str]:
    plats = []
    if sys.platform.startswith("linux") and sys.maxsize > 2**32:
        plats.append("linux64")
    if _mingw():
        plats.append("win64")
    return plats


def _compile(platform: str, src_dir: Path, c_files: list[str], out: Path) -> None:
    if platform == "linux64":
        cc = shlex.split(os.environ.get("CC", "cc"))
        extra = ["-fPIC", "-fvisibility=hidden"]
        libs = ["-lm"]
    elif platform == "win64":
        mingw = _mingw()
        if mingw is None:
            raise BuildError(f"win64 needs {MINGW} (Debian package gcc-mingw-w64-x86-64)")
        cc = shlex.split(mingw)
        # reproducible: no PE build time, no image base hashed from the output path, no CRT debug info
        extra = ["-static-libgcc", "-s", "-Wl,--no-insert-timestamp", "-Wl,--disable-auto-image-base"]
        libs = []
    else:
        raise BuildError(f"unknown platform {platform!r} (known: {', '.join(PLATFORMS)})")
    if shutil.which(cc[0]) is None:
        raise BuildError(f"no C compiler {cc[0]!r}: install gcc or set CC")
    cmd = cc + CFLAGS + extra + ["-I", str(src_dir), "-o", str(out)] + [str(src_dir / f) for f in c_files] + libs
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise BuildError(f"compiling for {platform} failed ({' '.join(cmd[:len(cc)])} ...):\n"
                         f"{res.stdout}{res.stderr}")
    if res.stderr.strip():  # warnings: show them, the build still counts
        print(res.stderr, file=sys.stderr, end="")


def build_native(model, fmi_version: int, dest, platforms=None,
                 configuration: interface.Configuration | None = None) -> Path:
    """Build the native FMU ``model`` (e.g. "QuadrotorC") as FMI ``fmi_version`` into ``dest``;
    with ``configuration``, its start values replaced (a configured build)."""
    m = _model(model)
    if fmi_version not in (2, 3):
        raise BuildError(f"FMI version must be 2 or 3, got {fmi_version!r}")
    plats = list(platforms) if platforms is not None else available_platforms()
    if not plats:
        raise BuildError("no platform to build for (needs linux64 or mingw-w64)")
    for p in plats:
        if p not in PLATFORMS:
            raise BuildError(f"unknown platform {p!r} (known: {', '.join(PLATFORMS)})")
    dest = Path(dest).resolve()
    ident = m.identifier(fmi_version)
    staged = _stage_sources(m, fmi_version)
    c_files = _c_files(staged)
    try:
        generated = _generated(m, fmi_version, c_files, configuration)
    except ValueError as e:   # a configured start the declaration does not allow
        raise BuildError(str(e)) from None
    digest = content_hash(m, fmi_version, configuration)
    from system.engine.packing import ArchiveWriter, EpochError, source_date_epoch
    try:
        epoch = source_date_epoch()
    except EpochError as e:
        raise BuildError(str(e)) from None
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="qcosim_native_") as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        src.mkdir()
        for name, path in staged.items():
            shutil.copyfile(path, tmp / name)
        for name, text in generated.items():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp / name).write_text(text, encoding="utf-8")
        binaries = {}
        for p in plats:
            folder = PLATFORMS[p][0 if fmi_version == 2 else 1]
            lib = tmp / "binaries" / folder / (ident + PLATFORMS[p][2])
            lib.parent.mkdir(parents=True, exist_ok=True)
            _compile(p, src, c_files, lib)
            binaries[f"binaries/{folder}/{lib.name}"] = lib
        marker = f"{ident}\nFMI {fmi_version}.0 co-simulation\ninputs sha256 {digest}\n"
        if configuration is not None:
            marker += configuration.describe() + "\n"
        fd, part = tempfile.mkstemp(prefix=dest.name + ".", suffix=".part", dir=dest.parent)
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(part, 0o666 & ~umask)  # an ordinary file, not mkstemp's 0600
        try:
            with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
                out = ArchiveWriter(zf, epoch)   # reproducible under SOURCE_DATE_EPOCH
                out.add_bytes("modelDescription.xml", generated["modelDescription.xml"])
                for name, lib in binaries.items():
                    out.add_file(name, lib)
                for name in sorted(set(staged) | {n for n in generated if n.startswith("sources/")}):
                    out.add_file(name, tmp / name)
                out.add_bytes("documentation/index.html", generated["documentation/index.html"])
                out.add_bytes(f"resources/{ident}.txt", marker)
            os.replace(part, dest)
        except BaseException:
            if os.path.exists(part):
                os.unlink(part)
            raise
    return dest


CONFIGURED_CACHE_SIZE = 64   # configured FMUs kept in a cache folder, newest used first (our rule)


def build_configured(model, fmi_version: int, configuration: interface.Configuration, cache: Path,
                     platforms=None) -> Path:
    """The configured build of ``model`` in the folder ``cache``, named by its content hash
    (``<identifier>-<hash>.fmu``): built when missing, reused otherwise."""
    m = _model(model)
    plats = sorted(platforms) if platforms is not None else available_platforms()
    digest = hashlib.sha256(f"{content_hash(m, fmi_version, configuration)}|{plats}".encode()).hexdigest()
    cache = Path(cache)
    dest = cache / f"{m.identifier(fmi_version)}-{digest[:20]}.fmu"
    if dest.is_file():
        os.utime(dest)   # recently used: kept by the pruning below
        return dest
    build_native(m, fmi_version, dest, plats, configuration)
    kept = sorted(cache.glob("*.fmu"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in kept[CONFIGURED_CACHE_SIZE:]:
        old.unlink(missing_ok=True)
    return dest


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m components.native.build",
                                 description="Build a native FMU (FMI 2.0 or 3.0) of a project model.")
    ap.add_argument("model", help=f"native model ({', '.join(MODELS)})")
    ap.add_argument("--fmi", type=int, choices=(2, 3), default=None, help="FMI version (default 2)")
    ap.add_argument("--platform", action="append", choices=sorted(PLATFORMS), default=None,
                    help="a platform to compile for, repeatable (default: every available one)")
    ap.add_argument("out", help="the .fmu file to write")
    args = ap.parse_args(argv)
    try:
        m, implied = lookup(args.model)
    except KeyError:
        print(f"components.native.build: unknown native model {args.model!r} (known: {', '.join(MODELS)})",
              file=sys.stderr)
        return 2
    version = args.fmi or implied or 2
    if implied and args.fmi and implied != args.fmi:
        print(f"components.native.build: {args.model} is an FMI {implied} name but --fmi {args.fmi} was given",
              file=sys.stderr)
        return 2
    if not args.out.endswith(".fmu"):
        print(f"components.native.build: output {args.out!r} must end in .fmu", file=sys.stderr)
        return 2
    from system.engine.packing import EpochError, source_date_epoch
    try:
        source_date_epoch()
    except EpochError as e:
        print(f"components.native.build: {e}", file=sys.stderr)
        return 2
    try:
        print(build_native(m, version, Path(args.out), args.platform))
    except BuildError as e:
        print(f"components.native.build: {m.identifier(version)}: {e}", file=sys.stderr)
        return 2 if "unknown" in str(e) or "needs" in str(e) else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
