"""The tools a build uses: the C compilers, fmpy's copy of the FMI headers, the platforms.

``CC`` overrides the linux64 compiler (default ``cc``), ``MINGW_CC`` the win64 one (default
``x86_64-w64-mingw32-gcc``, Debian package gcc-mingw-w64-x86-64). Which of them exist is part of
every FMU's digest (``signature``): an FMU built before mingw was installed is rebuilt, with its
win64 binary, once it is.
"""
from __future__ import annotations

import os
import shlex
import shutil
import sys
from pathlib import Path

MINGW = "x86_64-w64-mingw32-gcc"


class BuildError(RuntimeError):
    """An FMU could not be built (the message says which file or tool)."""


def fmi_headers() -> Path:
    """fmpy's copy of the FMI 2.0/3.0 standard headers (BSD licence, Modelica Association)."""
    import fmpy
    inc = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (inc / "fmi2Functions.h").is_file() or not (inc / "fmi3Functions.h").is_file():
        raise BuildError(f"FMI headers not found in fmpy's c-code folder ({inc.name})")
    return inc


def c_compiler() -> list[str]:
    """The linux64 compiler's command (``CC``)."""
    return shlex.split(os.environ.get("CC", "cc"))


def mingw() -> str | None:
    """The win64 cross compiler's command when it is on PATH."""
    cc = os.environ.get("MINGW_CC", MINGW)
    words = shlex.split(cc)
    return cc if words and shutil.which(words[0]) else None


def available_platforms() -> list[str]:
    plats = []
    if sys.platform.startswith("linux") and sys.maxsize > 2**32:
        plats.append("linux64")
    if mingw():
        plats.append("win64")
    return plats


def signature() -> str:
    """The toolchain as a build's digest sees it: compilers named and which platforms exist."""
    return f"cc={os.environ.get('CC', 'cc')}|mingw={mingw() or ''}|platforms={','.join(available_platforms())}"
