"""--layer of benchmarks/bench.py: our FMI layer (components/pyfmu) against pythonfmu 0.7.0's
binary in the same FMUs, (a), (b) and (b') alternated, and the raw calls into the Python plant."""
from __future__ import annotations

import os
import shutil
import statistics
import tempfile
from collections import defaultdict
from pathlib import Path

from quadrotor_cosim.benchmarks.bench_calls import layer_call_cost
from quadrotor_cosim.benchmarks.bench_common import scenario
from quadrotor_cosim.benchmarks.bench_ours import bench_floor, bench_master, pythonfmu_binary_variants
from quadrotor_cosim.system.project import resolve


def main(scen: Path, stop: float, reps: int) -> int:
    """Our FMI layer against pythonfmu 0.7.0's binary, alternated in one process (--layer)."""
    load0 = os.getloadavg()[0]
    sc = scenario(scen, stop)
    tmp = tempfile.mkdtemp(prefix="qcosim_bench_layer_")
    sc_pf = scenario(scen, stop, components=pythonfmu_binary_variants(sc, tmp))
    R = defaultdict(list)
    for r in range(reps):
        R["a"].append(bench_floor(sc, stop)[0])
        ours = bench_master(sc, stop, "gauss-seidel")[0]
        pf = bench_master(sc_pf, stop, "gauss-seidel")[0]
        R["b"].append(ours)
        R["b_pf"].append(pf)
        R["ratio"].append(pf / ours)
    plant = next(c.fmu for c in resolve(sc).components if c.name == "plant")
    plant_pf = next(c.fmu for c in resolve(sc_pf).components if c.name == "plant")
    costs = [(layer_call_cost(plant), layer_call_cost(plant_pf)) for _ in range(3)]
    lo = [min(c[0][i] for c in costs) for i in range(4)]
    lp = [min(c[1][i] for c in costs) for i in range(4)]
    med = {k: statistics.median(v) for k, v in R.items()}
    mn = {k: min(v) for k, v in R.items()}
    print(f"FMI layer comparison: {scen.name}, {stop:g} s, {reps} alternated repeats, "
          f"load average (1 min) before / after {load0:.2f} / {os.getloadavg()[0]:.2f}")
    print(f"(a) floor          µs/step median {med['a']:.1f}  min {mn['a']:.1f}")
    print(f"(b) our layer      µs/step median {med['b']:.1f}  min {mn['b']:.1f}  ratio to (a) {med['b'] / med['a']:.2f}"
          f" (minima {mn['b'] / mn['a']:.2f})")
    print(f"(b') pythonfmu's   µs/step median {med['b_pf']:.1f}  min {mn['b_pf']:.1f}  ratio to (a) "
          f"{med['b_pf'] / med['a']:.2f} (minima {mn['b_pf'] / mn['a']:.2f})")
    print(f"(b') / (b) within each repeat: median {med['ratio']:.3f} (min {min(R['ratio']):.3f}, max "
          f"{max(R['ratio']):.3f}); ratio of the minima {mn['b_pf'] / mn['b']:.3f}")
    print(f"raw calls into the Python plant: getReal(12) ours {lo[0]:.2f} / pythonfmu's {lp[0]:.2f} µs, "
          f"setReal(4) {lo[1]:.2f} / {lp[1]:.2f} µs; the Python get_real / set_real alone {lo[2]:.2f} / {lo[3]:.2f} µs "
          "(pythonfmu's binary calls them; ours does their work in C)")
    shutil.rmtree(tmp, ignore_errors=True)
    return 0
