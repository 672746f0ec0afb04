"""What the build makes: each component folder's ``component.toml``, read into FMU sources.

A component folder under ``components/`` declares its FMUs in ``component.toml``
(docs/contributing.md, "Adding a component")::

    [[python]]                     # a Python FMU: the class, packed with its folder and common/
    model = "Quadrotor"            # model identifier = FMU file name
    class = "shell:Quadrotor"      # module of this folder : the FMU class
    requires = ["rotorpy"]         # optional: packages it imports that the project may lack

    [[native]]                     # the C build of a declaration, as FMI 2.0 and FMI 3.0
    model = "QuadrotorC"           # FMI 2.0 identifier; FMI 3.0: QuadrotorC_FMI3
    class = "shell:Quadrotor"      # the declaration (VARIABLES) it offers
    sources = ["model.c", "model.h", "adapter.c", "adapter.h"]   # relative to the folder

The declaration is read from a staged copy of exactly the files an FMU is made of
(``load_class``): what is hashed is what is described, whether the folder is the checkout's,
the installed package's or a test fixture's.
"""
from __future__ import annotations

import ast
import hashlib
import importlib
import importlib.util
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

COMPONENTS = Path(__file__).resolve().parents[2] / "components"
DECLARATION = "component.toml"
FMI3_SUFFIX = "_FMI3"
COMMON = "common"
NATIVE_GLUE = COMPONENTS / "native"    # the C glue of every native FMU (written once)
PYFMU_SOURCE = COMPONENTS / "pyfmu" / "pyfmu.c"   # the FMI layer of every Python FMU
HERE = Path(__file__).resolve().parent
# the build's own modules: part of every FMU's digest (a changed generator rebuilds)
BUILD_MODULES = tuple(sorted(HERE.glob("*.py"))) + (HERE.parents[1] / "system" / "engine" / "packing.py",)


class DeclarationError(ValueError):
    """A component.toml, a class or a source file that the build cannot use (names the file)."""


@dataclass(frozen=True)
class FmuSource:
    """One FMU the build can make."""

    name: str                     # model identifier = FMU file stem
    folder: Path                  # the component folder
    module: str                   # module of the folder that defines the class
    cls: str                      # the FMU class (a ProjectSlave)
    kind: str = "python"          # "python" or "native"
    fmi_version: int = 2
    sources: tuple[Path, ...] = ()       # native: the C files of the core and adapter
    packages: tuple[Path, ...] = field(default=())   # the declaration's folders (common first): a
    # Python FMU packs them, a native one is generated from them (read once: discover() caches)
    requires: tuple[str, ...] = ()       # python: modules of optional extras it imports

    def missing(self) -> list[str]:
        """The ``requires`` modules this Python cannot import (the FMU's would fail)."""
        return [m for m in self.requires if importlib.util.find_spec(m) is None]

    @property
    def native(self) -> bool:
        return self.kind == "native"

    @property
    def declared(self) -> str:
        """``<folder>/<module>.py:<Class>``, for messages and generated comments."""
        return f"{self.folder.name}/{self.module}.py:{self.cls}"

    def files(self) -> list[Path]:
        """Every file the FMU is made from (its digest covers them, with the build's modules)."""
        out = [self.folder / DECLARATION] if (self.folder / DECLARATION).is_file() else []
        for pkg in self.packages or _declaration_packages(self.folder):
            out += _python_files(pkg)
        if self.native:
            out += sorted(set(self.sources) | {NATIVE_GLUE / f for f in glue_files(self.fmi_version)})
        return out


def glue_files(fmi_version: int) -> tuple[str, ...]:
    """The C glue files of components/native a native FMU of that FMI version compiles."""
    return ("native.h", "native.c", "fmi2Functions.c" if fmi_version == 2 else "fmi3Functions.c")


def _python_files(folder: Path) -> list[Path]:
    found = []
    for root, dirs, names in os.walk(folder):   # os.walk: cheaper than rglob + is_file
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        found += [Path(root, n) for n in sorted(names) if n.endswith(".py")]
    return found


def _relative_imports(path: Path) -> set[str]:
    """Sibling packages a module imports (``from ..common.fmi import x`` -> ``common``)."""
    try:
        tree = ast.parse(path.read_bytes(), str(path))
    except SyntaxError as e:
        raise DeclarationError(f"{path}: {e.msg} (line {e.lineno})") from None
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 2 and node.module:
            out.add(node.module.split(".")[0])
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.split(".")[0] in ("components", "quadrotor_cosim"):
            raise DeclarationError(f"{path}:{node.lineno}: component code imports its siblings "
                                   f"relatively ('from ..{COMMON}.fmi import …'), not as {node.module!r}: "
                                   "the FMU packs the folder under a name of its own")
    return out


def _declaration_packages(folder: Path) -> list[Path]:
    """common/, the folder and every sibling package its modules import (relative imports)."""
    root = folder.parent
    wanted = {COMMON: root / COMMON if (root / COMMON).is_dir() else COMPONENTS / COMMON}
    todo = [folder, wanted[COMMON]]
    seen = set()
    while todo:
        pkg = todo.pop()
        if pkg in seen:
            continue
        seen.add(pkg)
        wanted.setdefault(pkg.name, pkg)
        for f in _python_files(pkg):
            for dep in _relative_imports(f):
                cand = pkg.parent / dep
                if not cand.is_dir():
                    cand = COMPONENTS / dep
                if not (cand / "__init__.py").is_file():
                    raise DeclarationError(f"{f}: imports ..{dep}, which is no package beside {pkg.name}/")
                todo.append(cand)
    return [wanted[COMMON]] + sorted((p for n, p in wanted.items() if n != COMMON), key=lambda p: p.name)


def _entries(path: Path) -> dict:
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise DeclarationError(f"{path}: {e}") from None
    unknown = sorted(set(data) - {"python", "native"})
    if unknown:
        raise DeclarationError(f"{path}: unknown table(s) {', '.join(unknown)} (expected [[python]], [[native]])")
    return data


def _entry(path: Path, entry, kind: str) -> tuple[str, str, str]:
    keys = {"model", "class"} | ({"sources"} if kind == "native" else {"requires"})
    if not isinstance(entry, dict) or set(entry) - keys or not {"model", "class"} <= set(entry):
        raise DeclarationError(f"{path}: each [[{kind}]] has exactly the keys {', '.join(sorted(keys))}; "
                               f"got {entry!r}")
    model, spec = entry["model"], entry["class"]
    if not (isinstance(model, str) and model.isidentifier()):
        raise DeclarationError(f"{path}: model {model!r} is not an identifier")
    module, _, cls = str(spec).partition(":")
    if not (module.isidentifier() and cls.isidentifier()):
        raise DeclarationError(f"{path}: class {spec!r}: expected 'module:Class' (a module of this folder)")
    if not (path.parent / f"{module}.py").is_file():
        raise DeclarationError(f"{path}: class {spec!r}: no {module}.py in {path.parent.name}/")
    return model, module, cls


def read_folder(folder: Path) -> list[FmuSource]:
    """The FMUs one component folder declares (its component.toml)."""
    folder = Path(folder).resolve()
    path = folder / DECLARATION
    data = _entries(path)
    out = []
    packages = tuple(_declaration_packages(folder))
    for entry in data.get("python", []):
        model, module, cls = _entry(path, entry, "python")
        requires = entry.get("requires", [])
        if not (isinstance(requires, list) and all(isinstance(r, str) and r.isidentifier() for r in requires)):
            raise DeclarationError(f"{path}: [[python]] {model}: requires must be a list of module names, "
                                   f"got {requires!r}")
        out.append(FmuSource(model, folder, module, cls, "python", 2, (), packages, tuple(requires)))
    for entry in data.get("native", []):
        model, module, cls = _entry(path, entry, "native")
        files = entry.get("sources", [])
        if not (isinstance(files, list) and files and all(isinstance(f, str) for f in files)):
            raise DeclarationError(f"{path}: [[native]] {model}: sources must be a list of file names")
        sources = tuple((folder / f).resolve() for f in files)
        missing = [f for f, p in zip(files, sources) if not p.is_file()]
        if missing:
            raise DeclarationError(f"{path}: [[native]] {model}: no file {', '.join(missing)}")
        if not any(p.suffix == ".c" for p in sources):
            raise DeclarationError(f"{path}: [[native]] {model}: sources name no .c file")
        for version in (2, 3):
            name = model if version == 2 else model + FMI3_SUFFIX
            out.append(FmuSource(name, folder, module, cls, "native", version, sources, packages))
    return out


_DISCOVERED: dict = {}   # the declarations' and modules' (path, mtime, size) -> discover(), per process


def _tree_signature(root: Path) -> tuple:
    found = []
    for folder, dirs, names in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        found += [os.path.join(folder, n) for n in names if n.endswith((".py", ".toml"))]
    return stats(sorted(found))


def stats(files) -> tuple:
    return tuple((str(f), st.st_mtime_ns, st.st_size) for f in files for st in [os.stat(f)])


def discover(root: Path = COMPONENTS) -> dict[str, FmuSource]:
    """Every FMU of every component folder under ``root``, by model name (read again when a
    declaration or module changed; a run resolves a dozen FMUs)."""
    root = Path(root)
    sig = (str(root), _tree_signature(root))
    if sig not in _DISCOVERED:
        if len(_DISCOVERED) > 8:
            _DISCOVERED.clear()
        found: dict[str, FmuSource] = {}
        for decl in sorted(root.glob(f"*/{DECLARATION}")):
            for src in read_folder(decl.parent):
                if src.name in found:
                    raise DeclarationError(f"{decl}: model {src.name} also declared in "
                                           f"{found[src.name].folder / DECLARATION}")
                found[src.name] = src
        _DISCOVERED[sig] = found
    return dict(_DISCOVERED[sig])


def native_of() -> dict[str, str]:
    """Python model name -> its native FMI 2.0 model (the same declaration), for --native."""
    by_decl = {}
    sources = discover()
    for s in sources.values():
        if s.native and s.fmi_version == 2:
            by_decl[(s.folder, s.module, s.cls)] = s.name
    return {s.name: by_decl[(s.folder, s.module, s.cls)] for s in sources.values()
            if not s.native and (s.folder, s.module, s.cls) in by_decl}


def label(path: Path) -> str:
    """A file's name in digests and messages: ``components/…`` or ``system/…`` (the same in a
    checkout and an installed package), else ``<folder>/<file>`` (fmpy's FMI headers, fixtures)."""
    path = Path(path)
    for root in (COMPONENTS, COMPONENTS.parent / "system"):
        if path.is_relative_to(root):
            return path.relative_to(COMPONENTS.parent).as_posix()
    return f"{path.parent.name}/{path.name}"


def file_digest(files, salt: bytes = b"") -> str:
    """SHA-256 of files by their label and bytes."""
    h = hashlib.sha256(salt)
    for f in files:
        h.update(label(f).encode() + b"\0")
        h.update(Path(f).read_bytes())
    return h.hexdigest()


def stage(src: FmuSource, folder: Path, package: str) -> Path:
    """Copy the FMU's Python packages into ``folder/package`` (common/, the component, its
    sibling imports) and return that package folder; no file is changed: component code imports
    its siblings relatively, so the copy works under any package name."""
    dest = Path(folder) / package
    dest.mkdir(parents=True)
    init = COMPONENTS / "__init__.py"
    shutil.copyfile(init, dest / "__init__.py")
    for pkg in src.packages or _declaration_packages(src.folder):
        target = dest / pkg.name
        for f in _python_files(pkg):
            out = target / f.relative_to(pkg)
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(f, out)
    return dest


def load_class(src: FmuSource, configuration=None):
    """The FMU class, imported from a staged copy of the FMU's packages under a private name
    (never the checkout's or an extracted FMU's modules); forgotten by the import system
    afterwards, the class object kept."""
    digest = hashlib.sha256(str(src.folder).encode() + src.cls.encode()).hexdigest()[:10]
    package = f"_qcosim_decl_{digest}_{os.getpid()}"
    with tempfile.TemporaryDirectory(prefix="qcosim_decl_") as tmp:
        stage(src, Path(tmp), package)
        spec = importlib.util.spec_from_file_location(package, Path(tmp, package, "__init__.py"),
                                                      submodule_search_locations=[str(Path(tmp, package))])
        module = importlib.util.module_from_spec(spec)
        sys.modules[package] = module
        try:
            spec.loader.exec_module(module)
            mod = importlib.import_module(f"{package}.{src.folder.name}.{src.module}")
            cls = getattr(mod, src.cls, None)
            if cls is not None and not getattr(cls, "EQUATIONS", None) and getattr(mod, "EQUATIONS", None):
                cls.EQUATIONS = mod.EQUATIONS   # the documentation's paper equations
        except Exception as e:
            raise DeclarationError(f"{src.folder / DECLARATION}: importing {src.declared} failed: "
                                   f"{type(e).__name__}: {e}") from None
        finally:
            for name in [m for m in sys.modules if m == package or m.startswith(package + ".")]:
                del sys.modules[name]
    if cls is None or not hasattr(cls, "VARIABLES"):
        raise DeclarationError(f"{src.folder / DECLARATION}: {src.declared} is not an FMU class with VARIABLES")
    return cls


def source(name: str) -> FmuSource:
    """The FMU of that model name (``Quadrotor``, ``QuadrotorC``, ``QuadrotorC_FMI3``)."""
    sources = discover()
    if name not in sources:
        raise DeclarationError(f"no FMU named {name!r} in any components/*/{DECLARATION} "
                               f"(known: {', '.join(sorted(sources))})")
    return sources[name]
