"""Per-user folders: where generated files go when the package is not a source checkout; and the
check of a path's text (``check_path_text``: no NUL, no name over NAME_MAX bytes) every input uses.

A source checkout (pyproject.toml beside the package folders) builds FMUs into build/fmus/ of
the checkout, as before. An installed package (site-packages is often read-only and shared)
builds into the per-user cache: platformdirs' user_cache_dir when platformdirs is installed,
else $XDG_CACHE_HOME or ~/.cache (the XDG base directory rule), in a folder named after the
distribution (``configure``, called by the project's wiring). ``<NAME>_CACHE`` (the name upper
case, '-' as '_') overrides both.
"""
from __future__ import annotations

import os
from pathlib import Path

from .errors import ConfigurationError

NAME_MAX = 255

_APP = {"name": "fmi-cosim"}   # the distribution's name, set by the project (configure)


def configure(distribution: str) -> None:
    _APP["name"] = distribution


def distribution() -> str:
    """The name of the distribution that uses the engine (pip install <name>[extra])."""
    return _APP["name"]


def cache_root() -> Path:
    app = distribution()
    env = os.environ.get(app.upper().replace("-", "_") + "_CACHE")
    if env:
        root = Path(env)
    else:
        try:
            from platformdirs import user_cache_dir
            root = Path(user_cache_dir(app, appauthor=False))
        except ImportError:
            root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / app
    root.mkdir(parents=True, exist_ok=True)
    return root


def is_source_checkout(root: Path) -> bool:
    """The folder holding the packages is a checkout of this project (not site-packages)."""
    return (root / "pyproject.toml").is_file() and (root / "components").is_dir()


def check_path_text(path, what: str) -> None:
    """A path that no file system can hold is bad input: a NUL character, or a name longer
    than NAME_MAX bytes (the Linux limit)."""
    text = os.fspath(path)
    if "\0" in text:
        raise ConfigurationError(f"{what} {text!r}: a path cannot contain a NUL character")
    for part in text.split(os.sep):
        try:
            n = len(part.encode("utf-8", "surrogateescape"))
        except UnicodeEncodeError:
            raise ConfigurationError(f"{what} {text!r}: not a valid file name") from None
        if n > NAME_MAX:
            raise ConfigurationError(f"{what} {text!r}: the name {part[:20]!r}... is {n} bytes long, "
                                     f"more than the {NAME_MAX} a file system allows")
