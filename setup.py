"""The package list of the wheel (the rest of the metadata is in pyproject.toml).

Installed, everything lives under one top-level package ``quadrotor_cosim`` that mirrors the
repository: quadrotor_cosim/system, quadrotor_cosim/components, quadrotor_cosim/benchmarks and
the data folder scenarios/ beside them, so the relative paths inside scenarios and
SSDs hold, and nothing is installed under the generic names ``system`` or ``components``.
Every module copied into the wheel is passed through system/import_names.py's ``rewrite``, so
the installed code imports itself as ``quadrotor_cosim.system.…`` (docs/install.md, "Import
names"); an editable install keeps the checkout's text.
"""
import functools
import importlib.util
import shutil
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


@functools.lru_cache(maxsize=None)
def _import_names():
    """system/import_names.py by its path (the build does not put the checkout on sys.path) and
    the dotted names of the tree's modules."""
    spec = importlib.util.spec_from_file_location("_quadrotor_cosim_import_names", HERE / "system" / "import_names.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, module.own_modules(HERE)


TOP = "quadrotor_cosim"
CODE = ["system", "system.*", "components", "components.*", "benchmarks"]
DATA = {  # package -> files that are not Python modules (scenarios, SSDs, C sources, ...)
    TOP: ["scenarios/*.toml", "scenarios/tuning/*.toml", "LICENSE"],
    f"{TOP}.system.quadrotor": ["*.ssd"],
    f"{TOP}.system.engine": ["csvmend/*.c", "cstep/*.c", "cstep/*.h"],
    f"{TOP}.components": ["**/*.c", "**/*.h", "**/*.txt", "**/*.xml", "**/*.json", "**/*.toml", "**/*.md"],
}


class BuildPy(build_py):
    """The top-level package is the repository root: of its own files only the data above,
    not the root's scripts (make.py). Each module is written with its import names rewritten."""

    def run(self):
        # a stale build/lib/quadrotor_cosim (an earlier build's files, a module since removed or
        # excluded) would go into the wheel: start from an empty one
        target = Path(self.build_lib) / TOP
        if target.is_dir() and not getattr(self, "editable_mode", False):
            shutil.rmtree(target)
        super().run()

    def find_package_modules(self, package, package_dir):
        mods = super().find_package_modules(package, package_dir)
        # compare_trees.py compares two source checkouts: meaningless in an installed package
        return [m for m in mods if m[0] != TOP and (m[0], m[1]) != (f"{TOP}.benchmarks", "compare_trees")]

    def build_module(self, module, module_file, package):
        outfile, copied = super().build_module(module, module_file, package)
        if getattr(self, "editable_mode", False):
            return outfile, copied
        names, modules = _import_names()
        text = Path(module_file).read_bytes().decode("utf-8")   # as written (line ends kept)
        new = names.rewrite(text, modules, module_file)
        if names.restore(new, modules, module_file) != text:   # the FMU packer reads them back
            raise SystemExit(f"{module_file}: the import-name rewrite is not reversible here "
                             "(system/import_names.py)")
        out = Path(outfile)
        out.unlink()    # a fresh file: never write through a link to the checkout's copy
        out.write_bytes(new.encode("utf-8"))
        return outfile, copied


packages = [TOP] + [f"{TOP}.{p}" for p in find_packages(include=CODE)]
setup(packages=packages, package_dir={TOP: "."}, package_data=DATA, include_package_data=False,
      cmdclass={"build_py": BuildPy})
