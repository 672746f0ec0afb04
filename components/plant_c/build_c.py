"""Build the C implementation of the plant interface, ``QuadrotorC.fmu``.

    python -m components.plant_c.build_c OUT.fmu

``build(dest)`` compiles ``quadrotor.c`` against the FMI 2.0 headers that fmpy
ships (``fmpy/c-code``) with the system C compiler into
``binaries/linux64/QuadrotorC.so`` and zips modelDescription.xml, the binary and
``sources/quadrotor.c`` into ``dest``. The file appears only when complete
(written beside ``dest`` and renamed). ``SOURCES`` lists the files the FMU
depends on (for staleness checks).

Compiler flags: ``-shared -fPIC -O2 -ffp-contract=off -fno-builtin-sin
-fno-builtin-cos``, never ``-ffast-math``: the C arithmetic must round exactly as
Python's float arithmetic does (no re-association, no fused multiply-add), and
sin/cos must be the libm functions Python's ``math`` calls (GCC would otherwise
merge a sin/cos pair into one ``sincos`` call), so that QuadrotorC and the Python
``Quadrotor`` agree to the last bit. ``CC`` in the environment overrides ``cc``
(e.g. ``CC="cc -fsanitize=address,undefined"``).
"""
from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
MODEL_IDENTIFIER = "QuadrotorC"
C_SOURCE = HERE / "quadrotor.c"
MODEL_DESCRIPTION = HERE / "modelDescription.xml"
SOURCES = [C_SOURCE, MODEL_DESCRIPTION, Path(__file__).resolve()]
CFLAGS = ["-shared", "-fPIC", "-O2", "-ffp-contract=off", "-fno-builtin-sin", "-fno-builtin-cos",
          "-std=c99", "-Wall", "-Wextra", "-fvisibility=hidden"]


def fmi_headers() -> Path:
    """Folder with fmi2Functions.h (fmpy's copy of the FMI 2.0 standard headers)."""
    import fmpy
    inc = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (inc / "fmi2Functions.h").is_file():
        raise FileNotFoundError(f"FMI 2.0 headers not found in {inc}")
    return inc


def _platform_dir() -> str:
    if sys.platform.startswith("linux"):
        return "linux64" if sys.maxsize > 2**32 else "linux32"
    if sys.platform == "darwin":
        return "darwin64"
    if sys.platform == "win32":
        return "win64" if sys.maxsize > 2**32 else "win32"
    raise RuntimeError(f"unsupported platform {sys.platform}")


def _shared_suffix() -> str:
    return {"darwin": ".dylib", "win32": ".dll"}.get(sys.platform, ".so")


def compile_library(out: Path) -> None:
    cc = shlex.split(os.environ.get("CC", "cc"))
    cmd = cc + CFLAGS + ["-I", str(fmi_headers()), "-o", str(out), str(C_SOURCE), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"compiling {C_SOURCE.name} failed ({' '.join(cmd)}):\n"
                           f"{res.stdout}{res.stderr}")
    if res.stderr.strip():  # warnings: show them, the build still counts
        print(res.stderr, file=sys.stderr, end="")


def build(dest: Path) -> Path:
    """Compile and package QuadrotorC into the FMU file ``dest``; return ``dest``."""
    dest = Path(dest).resolve()
    dest.parent.mkdir(parents=True, exist_ok=True)
    plat = _platform_dir()
    lib_name = MODEL_IDENTIFIER + _shared_suffix()
    with tempfile.TemporaryDirectory(prefix="qcosim_cfmu_") as tmp:
        lib = Path(tmp) / lib_name
        compile_library(lib)
        fd, part = tempfile.mkstemp(prefix=dest.name + ".", suffix=".part", dir=dest.parent)
        os.close(fd)
        try:
            with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
                zf.write(MODEL_DESCRIPTION, "modelDescription.xml")
                zf.write(lib, f"binaries/{plat}/{lib_name}")
                zf.write(C_SOURCE, f"sources/{C_SOURCE.name}")
            os.replace(part, dest)
        except BaseException:
            if os.path.exists(part):
                os.unlink(part)
            raise
    return dest


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or argv[0].startswith("-"):
        print("usage: python -m components.plant_c.build_c OUT.fmu", file=sys.stderr)
        return 2
    print(build(Path(argv[0])))
    return 0


if __name__ == "__main__":
    if shutil.which(shlex.split(os.environ.get("CC", "cc"))[0]) is None:
        raise SystemExit("no C compiler: install cc/gcc or set CC")
    sys.exit(main())
