"""Import names of the installed package: the wheel's code names itself ``quadrotor_cosim.…``.

A source checkout imports its top-level folders as ``system``, ``components`` and ``benchmarks``
(the design card names the folders). Those names are generic, so the wheel installs them under
one package, ``quadrotor_cosim``, and setup.py's build_py passes every module it copies into the
wheel through ``rewrite``, which puts ``quadrotor_cosim.`` in front of each place the code names
one of its own modules (docs/install.md, "Import names"):

* imports: ``from system.x import y``, ``import system.x as y``; ``import system.x`` becomes
  ``import quadrotor_cosim.system.x; from quadrotor_cosim import system`` (the name ``system``
  stays bound, on the same line);
* a string that is a module name, or ``module:attribute``, of the tree (``"system.run"``,
  ``"system.engine.execution:run_file"``), an f-string that starts with one
  (``f"components.{area}.{stem}"``), a module of the tree after ``-m`` in any string (a command
  line, or the one a message tells the user to run), and ``from system.x import …`` in a string
  that parses as Python code (``python -c``; ``import system.x`` there is refused).

Docstrings, comments and other text are left as written. ``restore`` is the inverse: system/build.py
reads the sources it packs into a Python FMU through it, so an FMU built from the installed
package packs the repository's text (the same digest, package name and GUID as from a checkout).
setup.py checks ``restore(rewrite(text)) == text`` for every module. Stdlib only: setup.py runs
it in the build environment.
"""
from __future__ import annotations

import ast
import bisect
import re
from pathlib import Path

PACKAGE = "quadrotor_cosim"        # the one top-level package of the wheel (setup.py)
OWN = ("system", "components", "benchmarks")   # the repository's top-level packages
_OWN = "|".join(OWN)
_P = re.escape(PACKAGE) + r"\."
# a module name, or module:attribute, as the whole string
_NAME = re.compile(rf"(?:{_P})?((?:{_OWN})(?:\.\w+)+)(?::\w+(?:\.\w+)*)?")
_FPREFIX = re.compile(rf"(?:{_P})?((?:{_OWN})(?:\.\w+)*)\.")           # f"components.{...}"
_DASH_M = re.compile(rf"(-m\s+)((?:{_P})?)((?:{_OWN})(?:\.\w+)+)".encode())
_CODE_FROM = re.compile(rf"(\bfrom[ \t]+)((?:{_P})?)((?:{_OWN})(?:\.\w+)*)([ \t]+import\b)".encode())
_QUOTE = re.compile(rb"[rRuUbBfF]*('''|\"\"\"|'|\")")
_FROM_KW = re.compile(rb"from(?:\s|\\)+")
_PREFIX = (PACKAGE + ".").encode()


class RewriteError(ValueError):
    """A place that names our modules in a form the rewrite does not handle."""


def own_modules(root: Path) -> frozenset[str]:
    """Dotted names of every module and package under root/system, root/components, root/benchmarks."""
    root = Path(root)
    out = set()
    for top in OWN:
        for f in (root / top).rglob("*.py"):
            if "__pycache__" in f.parts:
                continue
            parts = list(f.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out.add(".".join(parts))
    return frozenset(out)


def rewrite(text: str, modules: frozenset[str], where: str = "<text>") -> str:
    """Bare names of our modules -> ``quadrotor_cosim.…`` (the wheel's copy)."""
    return _apply(text, modules, where, to_package=True)


def restore(text: str, modules: frozenset[str], where: str = "<text>") -> str:
    """The inverse of ``rewrite``: the repository's text of an installed module."""
    if PACKAGE + "." not in text:    # a checkout's file: nothing to undo (the common case, fast)
        return text
    return _apply(text, modules, where, to_package=False)


def bare_imports(text: str, where: str = "<text>") -> list[tuple[int, str]]:
    """(line, module) of every absolute import of a bare ``system``/``components``/``benchmarks``."""
    found = []
    for node in ast.walk(ast.parse(text, where)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] in OWN]
        elif isinstance(node, ast.ImportFrom) and not node.level and (node.module or "").split(".")[0] in OWN:
            found.append((node.lineno, node.module))
    return found


def _apply(text: str, modules: frozenset[str], where: str, to_package: bool) -> str:
    data = text.encode("utf-8")
    tree = ast.parse(data, where)
    starts = [0]
    for line in data.splitlines(keepends=True):
        starts.append(starts[-1] + len(line))

    def offset(lineno: int, col: int) -> int:    # ast columns count UTF-8 bytes
        return starts[lineno - 1] + col

    edits: dict[int, tuple[int, bytes]] = {}   # position -> (bytes removed, bytes inserted)

    def name_at(pos: int, name: str) -> None:
        """The dotted ``name`` written at ``pos``: prefix it, or take the prefix off."""
        if not data.startswith(name.encode(), pos):
            raise RewriteError(f"{where}:{_line(starts, pos)}: {name!r} is not written as such here")
        if to_package and name.split(".")[0] in OWN:
            edits[pos] = (0, _PREFIX)
        elif not to_package and _restorable(name, modules):
            edits[pos] = (len(_PREFIX), b"")

    in_fstring = {id(n) for j in ast.walk(tree) if isinstance(j, ast.JoinedStr)
                  for n in ast.walk(j) if n is not j}
    docstrings = {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Expr)}
    package_imports = {}     # start -> node of ``from quadrotor_cosim import system`` (restore)
    for node in ast.walk(tree):
        if (isinstance(node, ast.ImportFrom) and node.module == PACKAGE and not node.level
                and all(a.name in OWN and a.asname is None for a in node.names)):
            package_imports[offset(node.lineno, node.col_offset)] = node

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            bound = []
            for alias in node.names:
                name_at(offset(alias.lineno, alias.col_offset), alias.name)
                if alias.asname is None:
                    bound.append(alias.name.split(".")[0])
            end = offset(node.end_lineno, node.end_col_offset)
            if to_package:
                own = sorted({b for b in bound if b in OWN})
                if own:
                    edits[end] = (0, f"; from {PACKAGE} import {', '.join(own)}".encode())
            else:
                follow = package_imports.get(end + 2)
                if follow is not None and data[end:end + 2] == b"; " and any(
                        a.name.startswith(_PREFIX.decode()) and a.asname is None for a in node.names):
                    edits[end] = (offset(follow.end_lineno, follow.end_col_offset) - end, b"")
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            start = offset(node.lineno, node.col_offset)
            m = _FROM_KW.match(data, start)
            if m is None:
                raise RewriteError(f"{where}:{node.lineno}: cannot find the module of this import")
            name_at(m.end(), node.module)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in in_fstring \
                and id(node) not in docstrings:
            _string(node, node.value, _NAME, data, offset, name_at, modules, edits, where, to_package)
        elif isinstance(node, ast.JoinedStr) and id(node) not in docstrings and id(node) not in in_fstring:
            first = node.values[0] if node.values else None
            value = first.value if isinstance(first, ast.Constant) else ""
            _string(node, value, _FPREFIX, data, offset, name_at, modules, edits, where, to_package)

    out = data
    for pos in sorted(edits, reverse=True):
        removed, inserted = edits[pos]
        out = out[:pos] + inserted + out[pos + removed:]
    return out.decode("utf-8")


def _string(node, value, whole, data, offset, name_at, modules, edits, where, to_package) -> None:
    start, end = offset(node.lineno, node.col_offset), offset(node.end_lineno, node.end_col_offset)
    m = whole.fullmatch(value) if value else None
    if m is not None and _written(m.group(0), m.group(1), modules, to_package):
        q = _QUOTE.match(data, start)
        name_at(q.end(), m.group(0).split(":")[0].rstrip("."))
    segment = data[start:end]
    for m in _DASH_M.finditer(segment):         # "... -m system.build ..."
        if _written(m.group(2) + m.group(3), m.group(3).decode(), modules, to_package):
            name_at(start + m.start(2), (m.group(2) + m.group(3)).decode())
    if isinstance(node, ast.Constant) and "import" in value:
        try:
            code = ast.parse(value)
        except SyntaxError:
            return
        if to_package and any(isinstance(n, ast.Import) and any(a.name.split(".")[0] in OWN for a in n.names)
                              for n in ast.walk(code)):
            raise RewriteError(f"{where}:{node.lineno}: Python code in a string imports our modules with "
                               "'import …'; write 'from … import …' (system/import_names.py)")
        if not any(isinstance(n, ast.ImportFrom) for n in ast.walk(code)):
            return
        for m in _CODE_FROM.finditer(segment):   # "...; from system.engine.x import y; ..."
            if _written(m.group(2) + m.group(3), m.group(3).decode(), modules, to_package, bare_ok=True):
                name_at(start + m.start(2), (m.group(2) + m.group(3)).decode())


def _written(text, name: str, modules: frozenset[str], to_package: bool, bare_ok: bool = False) -> bool:
    """``text`` (as found) names our module ``name`` in the form this direction changes."""
    if isinstance(text, bytes):
        text = text.decode()
    prefixed = text.startswith(PACKAGE + ".")
    known = name in modules or name in OWN and (bare_ok or text.rstrip(".") != text)
    return known and prefixed != to_package


def _restorable(name: str, modules: frozenset[str]) -> bool:
    rest = name[len(PACKAGE) + 1:] if name.startswith(PACKAGE + ".") else ""
    return rest.split(".")[0] in OWN


def _line(starts: list[int], pos: int) -> int:
    return bisect.bisect_right(starts, pos)
