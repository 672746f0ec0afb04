"""The shape of the code: imports point one way, with no circle (issue 23).

Every module of system/, components/, benchmarks/ and studies/ is parsed (``ast``; imports inside
functions count too) into a graph of our own modules:

* no import circle among them (a file that imports a file that imports it back);
* nothing under components/ imports system/ (components/ is what ships inside an FMU; the build
  reads it, never the other way), and component code imports its siblings relatively only;
* no absolute import of the bare names ``system``, ``components``, ``benchmarks``: the code names
  itself ``quadrotor_cosim.…`` in a checkout and installed alike (docs/decisions.md);
* no product module puts a folder on ``sys.path``.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]
TOPS = ("system", "components", "benchmarks", "studies")
PACKAGE = "quadrotor_cosim"


def _modules() -> dict[str, Path]:
    out = {}
    for top in TOPS:
        for f in sorted((ROOT / top).rglob("*.py")):
            if "__pycache__" in f.parts:
                continue
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = f
    return out


MODULES = _modules()


def _target(name: str) -> str | None:
    """Our module that importing ``name`` executes last (the deepest of ours it names)."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        cand = ".".join(parts[:n])
        if cand in MODULES:
            return cand
    return None


def _imports(module: str, path: Path) -> list[tuple[int, str, int, str]]:
    """(line, imported module of ours, relative level, as written) for every import in the file."""
    tree = ast.parse(path.read_bytes(), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                found.append((node.lineno, a.name, 0, a.name))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for a in node.names:   # `from pkg import module` imports that module
                found.append((node.lineno, f"{mod}.{a.name}" if f"{mod}.{a.name}".removeprefix(PACKAGE + ".")
                              in MODULES else mod, node.level, node.module or ""))
    out = []
    for line, name, level, written in found:
        ours = name.removeprefix(PACKAGE + ".") if name.startswith(PACKAGE + ".") or level else None
        if ours is None and name.split(".")[0] in TOPS:
            ours = name
        target = _target(ours) if ours else None
        if target is not None and target != module:
            out.append((line, target, level, written))
    return out


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def _cycles() -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for _, w, _, _ in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    return out


def test_the_graph_sees_the_imports():
    assert len(MODULES) > 80
    assert ("system.engine.master" in {t for _, t, _, _ in GRAPH["system.run"]}
            or "system.engine.execution" in {t for _, t, _, _ in GRAPH["system.run"]})
    assert "components.common.fmi" in {t for _, t, _, _ in GRAPH["components.plant.shell"]}   # relative


def test_no_import_circle():
    assert _cycles() == []


def test_the_circle_check_finds_a_circle(monkeypatch):
    monkeypatch.setitem(GRAPH, "system.engine.paths", GRAPH["system.engine.paths"] + [(1, "system.run", 0, "")])
    assert any("system.run" in c for c in _cycles())


def test_components_import_nothing_of_system_and_their_siblings_relatively():
    bad = []
    for module, imports in GRAPH.items():
        if not module.startswith("components."):
            continue
        for line, target, level, written in imports:
            if not target.startswith("components.") or not level:
                bad.append(f"{MODULES[module].relative_to(ROOT)}:{line}: imports {written or target}")
    assert not bad, "\n".join(bad)


def test_no_bare_absolute_import_of_our_folders():
    bad = [f"{MODULES[m].relative_to(ROOT)}:{line}: {written}" for m, imports in GRAPH.items()
           for line, _, level, written in imports if not level and written.split(".")[0] in TOPS]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("top", TOPS)
def test_no_product_module_changes_sys_path(top):
    bad = []
    for module, path in MODULES.items():
        if not module.startswith(top):
            continue
        for node in ast.walk(ast.parse(path.read_bytes(), str(path))):
            if isinstance(node, ast.Attribute) and node.attr in ("insert", "append") and \
                    isinstance(node.value, ast.Attribute) and node.value.attr == "path" and \
                    isinstance(node.value.value, ast.Name) and node.value.value.id == "sys":
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not bad, bad
