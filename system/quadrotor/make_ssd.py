"""Generate the project's SSP system files from the FMUs' own modelDescriptions.

    python -m quadrotor_cosim.system.quadrotor.make_ssd          # rewrite system/quadrotor/*.ssd
    python -m quadrotor_cosim.system.quadrotor.make_ssd --check  # exit 1 if a committed SSD is out of date

The SSDs are committed, readable and editable by hand; this script only saves
typing the ~100 connections and keeps connector types and units equal to what
the FMUs declare. Systems:

* ``quadrotor.ssd``: the paper's loop (Fig 2): trajectory, disturbance and
  noise generator, plant, sensor, filter (ASIF), controller (bioinspired).
* ``quadrotor_ideal.ssd``: perfect state feedback (no sensor, no filter):
  the controller reads the plant's true state.
* ``plant_only.ssd``: the plant alone, inputs set as parameters (hover, free fall).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from quadrotor_cosim.components.common.interface import ACC_CMD_NAMES as ACC
from quadrotor_cosim.components.common.interface import CONTROL_NAMES as CONTROLS
from quadrotor_cosim.components.common.interface import DISTURBANCE_NAMES as DIST
from quadrotor_cosim.components.common.interface import HOVER_THRUST
from quadrotor_cosim.components.common.interface import MEASURED_SUFFIX
from quadrotor_cosim.components.common.interface import MEASUREMENT_NOISE_PREFIX as V
from quadrotor_cosim.components.common.interface import PROCESS_NOISE_PREFIX as W
from quadrotor_cosim.components.common.interface import REFERENCE_NAMES as REFS
from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.system.build.library import ensure_built
from quadrotor_cosim.system.engine.ssp import write_ssd

ROOT = Path(__file__).resolve().parents[2]
FOLDER = Path(__file__).resolve().parent    # the .ssd files live beside this script

# component name -> model name (the FMU in build/fmus, resources/NAME.fmu in an .ssp)
FULL = [("trajectory", "Trajectory"), ("disturbance", "DisturbanceGenerator"), ("plant", "Quadrotor"),
        ("sensor", "Sensor"), ("filter", "ASIF"), ("controller", "BacksteppingController")]
IDEAL = [("trajectory", "Trajectory"), ("disturbance", "DisturbanceGenerator"), ("plant", "Quadrotor"),
         ("controller", "BacksteppingController")]


def connections_full():
    c = []
    c += [("trajectory", r, "controller", r) for r in REFS]
    c += [("disturbance", d, "plant", d) for d in DIST]
    c += [("disturbance", W + s, "plant", W + s) for s in STATES]
    c += [("disturbance", V + s, "sensor", V + s) for s in STATES]
    c += [("plant", s, "sensor", s) for s in STATES]
    c += [("sensor", s + MEASURED_SUFFIX, "filter", s + MEASURED_SUFFIX) for s in STATES]
    c += [("filter", s, "controller", s) for s in STATES]
    c += [("controller", u, "plant", u) for u in CONTROLS]
    c += [("controller", a, "filter", a) for a in ACC]
    return c


def connections_ideal():
    c = []
    c += [("trajectory", r, "controller", r) for r in REFS]
    c += [("disturbance", d, "plant", d) for d in DIST]
    c += [("disturbance", W + s, "plant", W + s) for s in STATES]
    c += [("plant", s, "controller", s) for s in STATES]
    c += [("controller", u, "plant", u) for u in CONTROLS]
    return c


def _component(name: str, model: str, fmu: Path, used: set[str], parameters=()):
    from fmpy import read_model_description
    md = read_model_description(str(fmu), validate=False)
    cons = []
    for v in md.modelVariables:
        if v.causality in ("input", "output") and v.name in used:
            cons.append((v.name, v.causality, v.type, v.unit))
    missing = used - {c[0] for c in cons}
    if missing:
        raise SystemExit(f"{model}: connected variables missing from its FMU: {sorted(missing)}")
    return {"name": name, "source": f"resources/{model}.fmu", "connectors": cons,
            "parameters": list(parameters)}


def _system(name, comps, conns, params=None, stop_time=None):
    params = params or {}
    fmus = ensure_built([m for _, m in comps])
    out = []
    for cname, model in comps:
        used = {b for a, b, _, _ in conns if a == cname} | {d for _, _, c, d in conns if c == cname}
        out.append(_component(cname, model, fmus[model], used, params.get(cname, ())))
    return out, conns, stop_time


def systems():
    hover = HOVER_THRUST
    return {
        "quadrotor.ssd": lambda: _system("quadrotor", FULL, connections_full(), stop_time=63.0),
        "quadrotor_ideal.ssd": lambda: _system("quadrotor_ideal", IDEAL, connections_ideal(), stop_time=63.0),
        "plant_only.ssd": lambda: _system(
            "plant_only", [("plant", "Quadrotor")], [],
            params={"plant": [("thrust", "Real", hover), ("model", "String", "paper")]}, stop_time=10.0),
    }


def generate(folder: Path, only=None) -> list[Path]:
    written = []
    for fname, make in systems().items():
        if only and fname not in only:
            continue
        try:
            comps, conns, stop = make()
        except KeyError as e:  # a component FMU does not exist (yet)
            print(f"skipping {fname}: no FMU script for {e}", file=sys.stderr)
            continue
        # keep connectors only for plant-only system (nothing connected): declare all inputs/outputs
        write_ssd(folder / fname, fname[:-4], comps, conns, stop_time=stop)
        written.append(folder / fname)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="fail if a committed SSD differs from a fresh one")
    args = ap.parse_args(argv)
    folder = FOLDER
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            stale = []
            for p in generate(Path(tmp)):
                if not (folder / p.name).is_file() or (folder / p.name).read_text() != p.read_text():
                    stale.append(p.name)
            if stale:
                print(f"out of date: {', '.join(stale)}; run python -m quadrotor_cosim.system.quadrotor.make_ssd",
                      file=sys.stderr)
                return 1
        return 0
    for p in generate(folder):
        print(f"wrote {p.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    exit_process(main())
