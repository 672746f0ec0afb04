"""What the parts of benchmarks/bench.py share: the clock, the machine, the scenarios they time."""
from __future__ import annotations

import os
import platform
import time
from pathlib import Path

from quadrotor_cosim.system.project import load_scenario

ROOT = Path(__file__).resolve().parents[1]

pc = time.perf_counter


def machine() -> dict:
    cpu = platform.processor() or ""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import fmpy
    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(),
            "platform": platform.platform(), "fmpy": fmpy.__version__}


def scenario(path, stop, **over):
    """The scenario at ``path`` run to ``stop`` with ``over`` as overrides; a metrics transient
    past the stop is halved to fit."""
    o = {"stop_time": stop}
    base = load_scenario(path)
    transient = float((base.metrics or {}).get("transient", 10.0))
    if transient >= stop:   # metrics.json refuses the NaN an empty "after transient" window gives
        o["metrics"] = {"transient": stop / 2}
    o.update(over)
    return load_scenario(path, o)


def native_scenario(path, stop, **over):
    """The same with every block native (what ``python system/run.py --native`` runs)."""
    from quadrotor_cosim.system.project import select_native
    return select_native(scenario(path, stop, **over))


def ssp_of(sc, tmp):
    """The system exported as a self-contained .ssp into ``tmp`` (for the third-party masters)."""
    from quadrotor_cosim.system.interop import export_ssp
    return export_ssp(sc, Path(tmp) / f"{sc.name}.ssp")


def fmt(x, nd=1):
    return "-" if x is None else f"{x:,.{nd}f}"
