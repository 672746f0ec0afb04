"""A native FMU (FMI 2.0 or 3.0) from its declaration, its C core and adapter, and the C glue.

``build_native(src, dest, platforms=None, configuration=None)`` generates modelDescription.xml
(description.py) and variables.h/.c (c_interface.py) from the declaration, compiles the glue
(components/native), the adapter and the core with the system C compiler for linux64 and, when
mingw-w64 is on PATH, for win64 into the same FMU (toolchain.py); packs ``sources/`` (every C file
and header, ``buildDescription.xml`` for FMI 3.0, so that ``fmpy compile`` rebuilds it),
``documentation/index.html`` and ``resources/<id>.txt``. The file appears only when complete
(written beside ``dest`` and renamed).

Compiler flags: ``-O2 -ffp-contract=off -fno-builtin-sin -fno-builtin-cos``, never
``-ffast-math``: the C arithmetic must round exactly as Python's float arithmetic does (no
re-association, no fused multiply-add), and sin/cos must be the libm functions Python's
``math`` calls (GCC would otherwise merge a sin/cos pair into one ``sincos`` call).

Configured builds (``configuration=description.Configuration(...)``): the same FMU with some
start values replaced by a scenario's parameter values (docs/native.md, "Configured FMUs");
``build_configured`` keeps them in a cache folder named by their content hash.
"""
from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from quadrotor_cosim.system.engine.packing import ArchiveWriter, EpochError, source_date_epoch

from . import c_interface, description
from .declarations import BUILD_MODULES, NATIVE_GLUE, FmuSource, file_digest, glue_files, load_class
from .documentation import documentation_html
from .toolchain import BuildError, available_platforms, c_compiler, fmi_headers, mingw, signature

FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
CFLAGS = ["-shared", "-O2", "-ffp-contract=off", "-fno-builtin-sin", "-fno-builtin-cos", "-std=c99",
          "-Wall", "-Wextra"]
PLATFORMS = {  # our name -> (FMI 2.0 folder, FMI 3.0 folder, suffix)
    "linux64": ("linux64", "x86_64-linux", ".so"),
    "win64": ("win64", "x86_64-windows", ".dll"),
}


def _generated(src: FmuSource, c_files: list[str], configuration=None) -> dict[str, str]:
    cls = load_class(src)
    if configuration is not None:
        cls = description.configure(cls, configuration)
    ident, version = src.name, src.fmi_version
    out = {
        "sources/variables.h": c_interface.c_header(cls, ident, version, src.declared),
        "sources/variables.c": c_interface.c_table(cls, src.declared),
    }
    if version == 2:
        out["modelDescription.xml"] = description.model_description_fmi2(cls, ident, c_files)
    else:
        out["modelDescription.xml"] = description.model_description_fmi3(cls, ident)
        out["sources/buildDescription.xml"] = description.build_description_fmi3(ident, c_files)
    out["documentation/index.html"] = documentation_html(cls, ident, None, version, src.declared)
    return out


def staged_sources(src: FmuSource) -> dict[str, Path]:
    """archive name -> file on disk, for every hand-written file under sources/ (one flat folder,
    as the FMI standard's sources/ is)."""
    files = {f"sources/{f}": NATIVE_GLUE / f for f in glue_files(src.fmi_version)}
    for path in src.sources:
        name = f"sources/{path.name}"
        if name in files and files[name] != path:
            raise BuildError(f"{src.name}: source {path.name} clashes with {files[name]} in sources/")
        files[name] = path
    inc = fmi_headers()
    for h in FMI_HEADERS[src.fmi_version]:
        files[f"sources/{h}"] = inc / h
    return files


def _c_files(staged: dict[str, Path]) -> list[str]:
    return sorted({Path(a).name for a in staged if a.endswith(".c")} | {"variables.c"})


def content_hash(src: FmuSource, configuration=None) -> str:
    """SHA-256 of the FMU's inputs: the declaration's packages, the C sources and glue, the FMI
    headers, the build's own modules (the generators), flags, toolchain and configuration."""
    files = list(src.files()) + sorted(set(staged_sources(src).values()) - set(src.files()))
    salt = f"{src.name}|{src.fmi_version}|{CFLAGS}|{signature()}|{configuration!r}".encode()
    return file_digest(files + list(BUILD_MODULES), salt)


def _compile(platform: str, src_dir: Path, c_files: list[str], out: Path) -> None:
    if platform == "linux64":
        cc = c_compiler()
        extra = ["-fPIC", "-fvisibility=hidden"]
        libs = ["-lm"]
    elif platform == "win64":
        cross = mingw()
        if cross is None:
            raise BuildError("win64 needs x86_64-w64-mingw32-gcc (Debian package gcc-mingw-w64-x86-64)")
        cc = shlex.split(cross)
        # reproducible: no PE build time, no image base hashed from the output path, no CRT debug info
        extra = ["-static-libgcc", "-s", "-Wl,--no-insert-timestamp", "-Wl,--disable-auto-image-base"]
        libs = []
    else:
        raise BuildError(f"unknown platform {platform!r} (known: {', '.join(PLATFORMS)})")
    if not cc or shutil.which(cc[0]) is None:
        raise BuildError(f"no C compiler {cc[0] if cc else ''!r}: install gcc or set CC")
    cmd = cc + CFLAGS + extra + ["-I", str(src_dir), "-o", str(out)] + [str(src_dir / f) for f in c_files] + libs
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise BuildError(f"compiling for {platform} failed ({' '.join(cmd[:len(cc)])} ...):\n"
                         f"{res.stdout}{res.stderr}")
    if res.stderr.strip():  # warnings: show them, the build still counts
        print(res.stderr, file=sys.stderr, end="")


def build_native(src: FmuSource, dest, platforms=None, configuration=None) -> Path:
    """Build the native FMU ``src`` into ``dest``; with ``configuration``, its start values
    replaced (a configured build)."""
    if not src.native:
        raise BuildError(f"{src.name} is a Python FMU, not a native one")
    plats = list(platforms) if platforms is not None else available_platforms()
    if not plats:
        raise BuildError("no platform to build for (needs linux64 or mingw-w64)")
    for p in plats:
        if p not in PLATFORMS:
            raise BuildError(f"unknown platform {p!r} (known: {', '.join(PLATFORMS)})")
    dest = Path(dest).resolve()
    ident, version = src.name, src.fmi_version
    staged = staged_sources(src)
    c_files = _c_files(staged)
    try:
        generated = _generated(src, c_files, configuration)
    except ValueError as e:   # a configured start the declaration does not allow
        raise BuildError(str(e)) from None
    digest = content_hash(src, configuration)
    try:
        epoch = source_date_epoch()
    except EpochError as e:
        raise BuildError(str(e)) from None
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="qcosim_native_") as tmp:
        tmp = Path(tmp)
        (tmp / "sources").mkdir()
        for name, path in staged.items():
            shutil.copyfile(path, tmp / name)
        for name, text in generated.items():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp / name).write_text(text, encoding="utf-8")
        binaries = {}
        for p in plats:
            folder = PLATFORMS[p][0 if version == 2 else 1]
            lib = tmp / "binaries" / folder / (ident + PLATFORMS[p][2])
            lib.parent.mkdir(parents=True, exist_ok=True)
            _compile(p, tmp / "sources", c_files, lib)
            binaries[f"binaries/{folder}/{lib.name}"] = lib
        marker = f"{ident}\nFMI {version}.0 co-simulation\ninputs sha256 {digest}\n"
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


def build_configured(src: FmuSource, configuration, cache: Path, platforms=None) -> Path:
    """The configured build of ``src`` in the folder ``cache``, named by its content hash
    (``<identifier>-<hash>.fmu``): built when missing or not the file built (its sha256, recorded
    beside it as ``.sha256``, differs: a damaged or replaced entry), reused otherwise."""
    from quadrotor_cosim.system.engine.cache import file_sha256
    plats = sorted(platforms) if platforms is not None else available_platforms()
    digest = hashlib.sha256(f"{content_hash(src, configuration)}|{plats}".encode()).hexdigest()
    cache = Path(cache)
    dest = cache / f"{src.name}-{digest[:20]}.fmu"
    sidecar = dest.with_name(dest.name + ".sha256")
    try:
        if dest.is_file() and sidecar.read_text().strip() == file_sha256(dest):
            os.utime(dest)   # recently used: kept by the pruning below
            return dest
    except OSError:
        pass
    build_native(src, dest, plats, configuration)
    part = sidecar.with_name(f"{sidecar.name}.{os.getpid()}.tmp")
    part.write_text(file_sha256(dest) + "\n")
    os.replace(part, sidecar)
    kept = sorted(cache.glob("*.fmu"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in kept[CONFIGURED_CACHE_SIZE:]:
        old.unlink(missing_ok=True)
        old.with_name(old.name + ".sha256").unlink(missing_ok=True)
    return dest
