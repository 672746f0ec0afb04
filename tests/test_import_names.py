"""The wheel's import-name rewrite (system/import_names.py, issue 16): what it changes, what it
leaves, that it is reversible on every module of the repository, and that rewritten code runs
beside another distribution's ``system`` package."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from system.import_names import OWN, RewriteError, bare_imports, own_modules, restore, rewrite

ROOT = Path(__file__).resolve().parents[1]
MODULES = frozenset({"system.run", "system.engine", "system.engine.paths", "components.plant",
                     "components.plant.shell"})


def test_imports_and_module_names_in_strings_are_rewritten():
    src = (
        "import system.engine.paths\n"
        "import os, components.plant as cp\n"
        "from system.engine import (paths,  # a comment\n"
        "    paths as p2)\n"
        "from system import run\n"
        "y = 'system.run'; z = \"components.plant.shell:Quadrotor\"\n"
        "f = f\"components.{x}.shell\"\n"
        "cmd = [sys.executable, \"-m\", \"system.run\", \"python -m system.engine.paths --x\"]\n"
        "code = \"import sys; from system.engine.paths import a\"\n")
    assert rewrite(src, MODULES) == (
        "import quadrotor_cosim.system.engine.paths; from quadrotor_cosim import system\n"
        "import os, quadrotor_cosim.components.plant as cp\n"
        "from quadrotor_cosim.system.engine import (paths,  # a comment\n"
        "    paths as p2)\n"
        "from quadrotor_cosim.system import run\n"
        "y = 'quadrotor_cosim.system.run'; z = \"quadrotor_cosim.components.plant.shell:Quadrotor\"\n"
        "f = f\"quadrotor_cosim.components.{x}.shell\"\n"
        "cmd = [sys.executable, \"-m\", \"quadrotor_cosim.system.run\", "
        "\"python -m quadrotor_cosim.system.engine.paths --x\"]\n"
        "code = \"import sys; from quadrotor_cosim.system.engine.paths import a\"\n")


def test_what_is_not_a_module_reference_is_left_as_written():
    src = (
        '"""Docstring: from system.run import x; python -m system.run"""\n'
        "# comment: import system.run\n"
        "from . import engine\n"
        "from .engine import paths\n"
        "import systemd, componentsx\n"
        "from system_tools import a\n"
        "p = ROOT / 'components' / 'system'\n"
        "n = 'system.json'; m = 'components.filter'   # a file name; a scenario table\n"
        "e = 'system.nothing'; w = '-m system.nothing'\n"
        "msg = 'from system.run import x failed'   # not Python: a message\n"
        "os.system('ls')\n")
    assert rewrite(src, MODULES) == src


def test_positions_count_utf8_bytes_and_line_ends_are_kept():
    src = 'u = "µ°"; from system.engine import paths\r\nv = "°"; w = "system.run"\r\n'
    out = rewrite(src, MODULES)
    assert out == ('u = "µ°"; from quadrotor_cosim.system.engine import paths\r\n'
                   'v = "°"; w = "quadrotor_cosim.system.run"\r\n')
    assert restore(out, MODULES) == src


def test_code_in_a_string_that_imports_our_modules_with_import_is_refused():
    with pytest.raises(RewriteError, match="from … import"):
        rewrite('code = "import sys; import system.engine.paths"\n', MODULES, "x.py")


def test_every_module_of_the_repository_round_trips():
    """setup.py refuses a module whose rewrite is not undone exactly (the FMU packer relies on it);
    the rewrite is idempotent and leaves no absolute import of a bare name."""
    modules = own_modules(ROOT)
    assert {"system.run", "components.plant.shell", "benchmarks.bench", "system.engine"} <= modules
    changed = 0
    for top in OWN:
        for f in sorted((ROOT / top).rglob("*.py")):
            if "__pycache__" in f.parts:
                continue
            text = f.read_bytes().decode("utf-8")
            new = rewrite(text, modules, str(f))
            changed += new != text
            assert restore(new, modules, str(f)) == text, f
            assert restore(text, modules, str(f)) == text, f     # a checkout's text is its own
            assert rewrite(new, modules, str(f)) == new, f
            assert bare_imports(new, str(f)) == [], f
    assert changed > 40, changed


def test_rewritten_code_runs_beside_a_distribution_named_system(tmp_path):
    """A rewritten two-module package in quadrotor_cosim/ runs with another ``system`` package
    first on the path: ``import system.x`` keeps the name ``system`` bound to ours inside the
    module, and the other one stays what ``import system`` gives."""
    checkout = tmp_path / "checkout"
    (checkout / "system").mkdir(parents=True)
    (checkout / "system" / "__init__.py").write_text("")
    (checkout / "system" / "a.py").write_text("VALUE = 'ours'\n")
    (checkout / "system" / "b.py").write_text(
        "import system.a\nfrom system.a import VALUE as V2\nimport importlib\n"
        "A = system.a.VALUE\nM = importlib.import_module('system.a').VALUE\n")
    modules = own_modules(checkout)
    assert modules == {"system", "system.a", "system.b"}
    site = tmp_path / "site"
    for f in checkout.rglob("*.py"):
        out = site / "quadrotor_cosim" / f.relative_to(checkout)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(rewrite(f.read_text(), modules, str(f)))
    other = tmp_path / "other" / "system"
    other.mkdir(parents=True)
    (other / "__init__.py").write_text("MARKER = 'the other system'\n")
    code = ("import json, system, quadrotor_cosim.system.b as b\n"
            "print(json.dumps([b.A, b.V2, b.M, system.MARKER, b.system.__name__]))")
    # -S and a folder of its own: neither this venv's editable install nor the checkout is seen
    res = subprocess.run([sys.executable, "-S", "-c", code], cwd=tmp_path, capture_output=True, text=True,
                         timeout=60, env={"PYTHONPATH": f"{other.parent}:{site}", "PATH": "/usr/bin:/bin"})
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout) == ["ours", "ours", "ours", "the other system", "quadrotor_cosim.system"]
