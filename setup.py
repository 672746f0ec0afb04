"""The package list of the wheel (the rest of the metadata is in pyproject.toml).

The repository root is the package ``quadrotor_cosim``: quadrotor_cosim/system,
quadrotor_cosim/components, quadrotor_cosim/benchmarks and the data folder scenarios/ beside them,
so the relative paths inside scenarios and SSDs hold and nothing is installed under the generic
names ``system`` or ``components``. The code imports itself as ``quadrotor_cosim.…`` in a
checkout (an editable install maps the package to the checkout) and in the wheel alike, so the
wheel's modules are the repository's files as they are (docs/decisions.md, "Import names").
"""
import shutil
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

TOP = "quadrotor_cosim"
CODE = ["system", "system.*", "components", "components.*", "benchmarks"]
DATA = {  # package -> files that are not Python modules (scenarios, SSDs, C sources, ...)
    TOP: ["scenarios/*.toml", "scenarios/tuning/*.toml", "scenarios/sweeps/*.toml", "LICENSE"],
    f"{TOP}.system.quadrotor": ["*.ssd"],
    f"{TOP}.system.engine": ["csvmend/*.c", "cstep/*.c", "cstep/*.h"],
    f"{TOP}.components": ["**/*.c", "**/*.h", "**/*.toml", "**/*.md"],
}


class BuildPy(build_py):
    """The top-level package is the repository root: of its own files only the data above,
    not the root's scripts (make.py, setup.py)."""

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
        return [m for m in mods if (m[0] != TOP or m[1] == "__init__")
                and (m[0], m[1]) != (f"{TOP}.benchmarks", "compare_trees")]


packages = [TOP] + [f"{TOP}.{p}" for p in find_packages(include=CODE)]
setup(packages=packages, package_dir={TOP: "."}, package_data=DATA, include_package_data=False,
      cmdclass={"build_py": BuildPy})
