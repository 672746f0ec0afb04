"""--long of benchmarks/bench.py (and tests/test_benchmark.py): the RSS of one long run_scenario,
sampled over simulated time in a fresh process."""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile

# the child runs in this interpreter, so it imports the same tree (the editable install's)
_LONG_CHILD = r"""
import json, resource, sys, time
from pathlib import Path
from quadrotor_cosim.system.engine.execution import run_scenario
from quadrotor_cosim.system.project import load_scenario
samples = []
def rss_mb():
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * 4096 / 2**20
sc = load_scenario(sys.argv[1], {"stop_time": float(sys.argv[2]), "plots": False})
every = max(int(float(sys.argv[3]) / sc.step), 1)
after_stream = {}
t0 = time.perf_counter()
def prog(done, total):
    if done % every == 0 or done == total:
        samples.append((done * sc.step, rss_mb()))
    if done == total:   # the stream is complete: metrics were accumulated along the way
        after_stream['rss_mb'] = rss_mb()
        after_stream['peak_mb'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        after_stream['wall_s'] = time.perf_counter() - t0
info = run_scenario(sc, Path(sys.argv[4]), progress=prog, plots=False)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"samples": samples, "peak_mb": peak, "stream": after_stream,
                  "wall_s": time.perf_counter() - t0, "steps": info["steps"],
                  "csv_mb": (Path(sys.argv[4]) / info["results"]).stat().st_size / 2**20}))
"""


def rss_profile(scenario, stop, sample_every, keep_dir=None) -> dict:
    """Run ``run_scenario`` to ``stop`` in a fresh process; RSS samples over simulated time,
    the peak RSS of the streaming phase and of the whole run (metrics included)."""
    with tempfile.TemporaryDirectory(prefix="qcosim_long_") as tmp:
        out = keep_dir or tmp
        res = subprocess.run([sys.executable, "-c", _LONG_CHILD, str(scenario), repr(stop),
                              repr(sample_every), str(out)], capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"long run failed:\n{res.stderr[-3000:]}")
        return json.loads(res.stdout.strip().splitlines()[-1])
