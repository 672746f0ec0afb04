"""benchmarks/bench.py runs (smoke mode), its floor reproduces the master bit for bit, and memory
stays flat on a streamed run (measured in a fresh process)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "scenarios" / "default.toml"


@pytest.mark.slow
def test_bench_smoke(tmp_path):
    out = tmp_path / "results.md"
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench.py"), "--smoke",
                          "--results", str(out)], cwd=tmp_path, capture_output=True, text=True,
                         timeout=240)
    assert res.returncode == 0, res.stderr[-3000:]
    text = out.read_text()
    assert text.strip() in res.stdout
    for label in ("(a) floor", "(b) our master, Gauss-Seidel", "(b) our master, Jacobi",
                  "(c) fmpy simulate_ssp", "(d) libcosim", "(e)", "nproc", "Python 3"):
        assert label in text, label
    assert "all bit-identical" in text
    # every row of the main table has a number (or (e) is explicitly skipped)
    rows = [l for l in text.splitlines() if l.startswith("| (")]
    for l in rows:
        cells = [c.strip() for c in l.strip("|").split("|")]
        if cells[0].startswith("(e)") and cells[1] == "-":
            assert "(e) skipped" in text
            continue
        assert float(cells[1].replace(",", "")) > 0, l
    for comp in ("trajectory", "disturbance", "plant", "sensor", "filter", "controller"):
        assert f"| {comp} |" in text


def test_floor_equals_master_gauss_seidel():
    """The floor's data flow is the master's: every value of the last step bit-identical."""
    from quadrotor_cosim.benchmarks.bench_ours import bench_master
    from quadrotor_cosim.benchmarks.floor import FloorLoop
    from quadrotor_cosim.system.project import load_scenario
    sc = load_scenario(DEFAULT, {"stop_time": 2.0})
    _, _, last_floor = FloorLoop(sc).run(2.0)
    _, _, last_master = bench_master(sc, 2.0, "gauss-seidel")
    common = [k for k in last_floor if k in last_master]
    assert len(common) >= 80
    assert [k for k in common if last_floor[k] != last_master[k]] == []


@pytest.mark.slow
def test_memory_flat_on_streamed_run():
    """RSS of run_scenario (results streamed to CSV, metrics accumulated in numpy blocks of 20 000
    rows by the quadrotor observer) sampled every 110 s of simulated time in a fresh process.

    Within the first block RSS rises by design (the block fills: about 15-20 MB at 100+ recorded
    columns), and between blocks it moves by several MB as numpy buffers are freed and reused
    (measured 77-93 MB over 110-660 s, not monotonic). A run that kept its rows would add about
    3 KB per row, about 140 MB between 220 s and 660 s (44 000 rows); the bound below is a quarter
    of that, above the measured buffer noise."""
    from quadrotor_cosim.benchmarks.bench_long import rss_profile
    prof = rss_profile(DEFAULT, 660.0, sample_every=110.0)
    samples = dict((round(t), m) for t, m in prof["samples"])
    assert {220, 660} <= set(samples), prof["samples"]
    growth = samples[660] - samples[220]
    print(f"\nRSS at 220/660 s: {samples[220]:.1f} / {samples[660]:.1f} MB "
          f"(growth {growth:+.2f} MB), peak {prof['peak_mb']:.0f} MB")
    assert growth < 35.0, prof["samples"]
