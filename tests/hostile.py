"""Builders of the hostile test FMUs: a C FMU that crashes, aborts, exits or hangs on purpose
(tests/fixtures/hostile_c/) and a third-party pythonfmu FMU that raises or busy-loops
(tests/fixtures/raw_pythonfmu/); and small systems of them."""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

FIXTURES = Path(__file__).parent / "fixtures"
MODES = {"none": 0, "segfault": 1, "abort": 2, "exit": 3, "hang": 4, "huge": 5}
WHERE = {"step": 0, "init": 1, "terminate": 2}


def build_hostile_c(dest_dir: Path) -> Path:
    import shutil

    import pytest
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        pytest.skip(f"no C compiler ({cc}) for the hostile C fixture FMU")
    src = FIXTURES / "hostile_c"
    so = Path(dest_dir) / "FxHostileC.so"
    subprocess.run([cc, "-shared", "-fPIC", "-O1", "-o", str(so),
                    str(src / "hostile.c")], check=True)
    fmu = Path(dest_dir) / "FxHostileC.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(src / "modelDescription.xml", "modelDescription.xml")
        zf.write(so, "binaries/linux64/FxHostileC.so")
    return fmu


def build_raw_pythonfmu(dest_dir: Path) -> Path:
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f",
                    str(FIXTURES / "raw_pythonfmu" / "FxRawHostile.py"), "-d", str(dest_dir)],
                   check=True, capture_output=True, cwd=dest_dir)
    return Path(dest_dir) / "FxRawHostile.fmu"


def with_our_layer(fmu: Path, identifier: str) -> Path:
    """A third-party pythonfmu FMU with its linux64 binary replaced by our FMI layer
    (system/build/layer.py), as our own Python FMUs carry it."""
    from quadrotor_cosim.system.build.layer import compile_layer
    lib, why = compile_layer()
    if lib is None:
        import pytest
        pytest.skip(f"our FMI layer cannot be compiled here: {why}")
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if not info.filename.startswith("binaries/"):
                zout.writestr(info, zin.read(info.filename))
        zout.write(lib, f"binaries/linux64/{identifier}.so")
    os.replace(tmp, fmu)
    return fmu


def hostile_system(tmp_path: Path, ramp: Path, hostile: Path, params: dict, extra: str = "",
                   name: str = "s.toml", stop_time: float = 1.0) -> Path:
    """src (FxRamp) -> bad (a hostile FMU); a scenario recording both."""
    from quadrotor_cosim.system.engine.ssp import write_ssd
    ssd = tmp_path / (Path(name).stem + ".ssd")
    kinds = {"mode": "Integer", "where": "Integer"}
    write_ssd(ssd, "hostile",
              [{"name": "src", "source": str(ramp), "connectors": [("y", "output", "Real", "m")]},
               {"name": "bad", "source": str(hostile), "connectors": [("u", "input", "Real", "m")],
                "parameters": [(k, kinds.get(k, "Real"), v) for k, v in params.items()]}],
              [("src", "y", "bad", "u")])
    p = tmp_path / name
    p.write_text(f'ssd = "{ssd.name}"\nstop_time = {stop_time}\noutputs = ["src.y", "bad.y"]\n' + extra)
    return p


def build_types_fmi3(dest_dir: Path) -> Path:
    """FxTypes3 (tests/fixtures/types_fmi3/): an FMI 3.0 FMU with Float64, Float32, Int32, UInt64,
    Boolean and array variables."""
    import shutil

    import pytest
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        pytest.skip(f"no C compiler ({cc}) for the FMI 3.0 types fixture FMU")
    src = FIXTURES / "types_fmi3"
    so = Path(dest_dir) / "FxTypes3.so"
    subprocess.run([cc, "-shared", "-fPIC", "-O1", "-o", str(so), str(src / "types3.c")], check=True)
    fmu = Path(dest_dir) / "FxTypes3.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(src / "modelDescription.xml", "modelDescription.xml")
        zf.write(so, "binaries/x86_64-linux/FxTypes3.so")
    return fmu
