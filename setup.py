"""The package list of the wheel (the rest of the metadata is in pyproject.toml).

Installed, everything lives under one top-level package ``quadrotor_cosim`` that mirrors the
repository: quadrotor_cosim/system, quadrotor_cosim/components, quadrotor_cosim/benchmarks and
the data folder scenarios/ beside them, so the relative paths inside scenarios and
SSDs hold, and nothing is installed under the generic names ``system`` or ``components``
(docs/install.md).
"""
from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

TOP = "quadrotor_cosim"
CODE = ["system", "system.*", "components", "components.*", "benchmarks"]
DATA = {  # package -> files that are not Python modules (scenarios, SSDs, C sources, ...)
    TOP: ["scenarios/*.toml", "scenarios/tuning/*.toml", "LICENSE"],
    f"{TOP}.system.quadrotor": ["*.ssd"],
    f"{TOP}.system.engine": ["csvmend/*.c", "cloop/*.c"],
    f"{TOP}.components": ["**/*.c", "**/*.h", "**/*.txt", "**/*.xml", "**/*.json", "**/*.toml", "**/*.md"],
}


class BuildPy(build_py):
    """The top-level package is the repository root: of its own files only the data above,
    not the root's scripts (make.py)."""

    def find_package_modules(self, package, package_dir):
        mods = super().find_package_modules(package, package_dir)
        return [m for m in mods if m[0] != TOP]


packages = [TOP] + [f"{TOP}.{p}" for p in find_packages(include=CODE)]
setup(packages=packages, package_dir={TOP: "."}, package_data=DATA, include_package_data=False,
      cmdclass={"build_py": BuildPy})
