"""run.py and metrics.json lead with the tracking RMSE after the transient, the whole-run figure
beside it (issue 25 item 4): the whole-run RMSE of the helix is mostly its start-up transient."""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from quadrotor_cosim.system.engine.results import read_csv
from quadrotor_cosim.system.run import main

pytestmark = pytest.mark.system


def test_run_and_metrics_lead_with_tracking_after_the_transient(tmp_path, capsys):
    out = tmp_path / "default"
    assert main(["--stop-time", "14", "--no-plots", "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    lines = [i for i, line in enumerate(printed) if "tracking RMSE" in line or "whole run" in line]
    assert printed[lines[0]].startswith("tracking RMSE after the 10 s transient [m, rad]: position ")
    assert printed[lines[0] + 1].startswith("  whole run, start-up included: position ")
    text = (out / "metrics.json").read_text()
    keys = list(json.loads(text))
    assert keys[:5] == ["tracking_position_rmse_after_transient_m", "tracking_rmse_after_transient", "transient_s",
                        "tracking_position_rmse_m", "tracking_rmse"]
    assert keys[5:] == sorted(keys[5:])     # the rest as before: sorted
    info = json.loads(text)
    assert list(info["estimation_rmse"]) == sorted(info["estimation_rmse"])   # nested tables sorted too
    # the figures printed are the file's, and the 3-D figure is the RMSE of the position error after 10 s
    pos = info["tracking_position_rmse_after_transient_m"]
    assert re.search(rf"position {pos:.4g},", printed[lines[0]])
    cols, data = read_csv(out / "results.csv")
    c = {n: data[:, i] for i, n in enumerate(cols)}
    after = c["time"] >= 10.0
    e2 = sum((c[f"plant.{a}"] - c[f"trajectory.{a}_d"]) ** 2 for a in ("x", "y", "z"))
    assert pos == pytest.approx(math.sqrt(float(np.mean(e2[after]))), rel=1e-12)
    assert pos < info["tracking_position_rmse_m"] / 3    # the whole run is mostly the start-up transient
