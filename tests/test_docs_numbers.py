"""No number in docs/filter.md and docs/controller.md that the code does not regenerate (issue 25
item 5): their generated blocks equal what the committed report's tables.json gives, and the
numbers typed in their text are recomputed here from the code that defines them (the ASIF's
constants, the Q/R closed form, the stability study of docs/controller.md section 3, every row)."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from quadrotor_cosim.components.common.interface import TABLE1, TABLE2
from quadrotor_cosim.components.controller.model import ControllerParams, default_gains
from quadrotor_cosim.components.filter.model import fixed_boundary, gaussian_two_sided_tail, riccati_steady_state
from quadrotor_cosim.system.quadrotor.paper import TABLE4 as PAPER_TABLE4
from quadrotor_cosim.system.quadrotor.report import docblocks

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
FILTER = (DOCS / "filter.md").read_text()
CONTROLLER = (DOCS / "controller.md").read_text()


def _in(text: str, number: str) -> None:
    assert number in text, number


def test_generated_blocks_are_the_committed_reports():
    tables = json.loads((DOCS / "report" / "tables.json").read_text())
    for doc, names in docblocks.BLOCKS.items():
        text = (DOCS / doc).read_text()
        for name in names:
            committed = docblocks.read_block(text, doc, name)
            assert committed is not None, f"{doc}: markers of {name} missing"
            assert committed == docblocks.block(doc, name, tables), f"{doc}/{name}: rerun --update-readme"


def test_filter_constants_in_the_text():
    """docs/filter.md 'ASIF constants', the switching rule and 'Which Q/R order'."""
    gamma, steps = 5.5, 12 * 6300
    tail = gaussian_two_sided_tail(gamma)
    _in(FILTER, f"P(|ν| > 5.5) = {tail:.1e}".replace("e-08", "e-8"))
    _in(FILTER, f"matches the model is {steps * tail:.1g}")
    _in(FILTER, f"2 × 75 600 × 3.8e-8 ≈ {2 * steps * tail:.1g}")
    _in(FILTER, f"= {fixed_boundary(1e-6, 1e-6, gamma) / 1e-3:.1f} √R")
    rho = [fixed_boundary(r, r, gamma) for r in (1e-6, 1e-5, 1e-7, 1e-6)]
    _in(FILTER, f"{rho[0]:.3g} m, {rho[1]:.3g} m/s, {rho[2]:.3g} rad and {rho[3]:.3g} rad/s".replace("0.00455", "4.55e-3"))
    for r, text in ((1e-6, "0.0055 rad/s per step"), (1e-5, "0.017 m/s per step")):
        p_prior, k_ss, _ = riccati_steady_state(r, r)
        assert f"{gamma * k_ss * math.sqrt(p_prior + r):.2g}" == text.split()[0], text
        _in(FILTER, text)
    _in(FILTER, f"gives b = {4 * 0.4 * 0.01:.3f}")               # the x4 roll disturbance per step
    _in(FILTER, f"b > {gamma / math.sqrt(20):.2f} for n = 20")
    _in(FILTER, f"√R = {math.sqrt(1e-6) / 1e-4:.1f}e-4")
    _in(FILTER, f"the paper's ASIF {PAPER_TABLE4['asif']['phi_dot']}e-4")
    k = (math.sqrt(5.0) - 1.0) / 2.0
    _in(FILTER, f"≈ {math.sqrt(k):.3f} σ")
    for var, text in ((1e-6, "7.86e-4"), (1e-5, "24.9e-4"), (1e-7, "2.49e-4")):
        p_prior, k_ss, p_post = riccati_steady_state(var, var)
        assert f"{math.sqrt(p_post) / 1e-4:.3g}e-4" == text
        _in(FILTER, text)


# docs/controller.md section 3: every row of the stability table, as the study runs it
ROWS = {
    "**Table 2, ξ̇_d backward difference (`difference`, default)** | bioinspired": ({}, "bioinspired", "difference"),
    "**Table 2, ξ̇_d backward difference (`difference`, default)** | conventional": ({}, "conventional", "difference"),
    "Table 2, ξ̇_d filtered, tau_xi_d = 0.1 s (`filtered`; default before issue 14) | bioinspired":
        ({}, "bioinspired", "filtered"),
    "Table 2, ξ̇_d filtered, tau_xi_d = 0.1 s (`filtered`) | conventional": ({}, "conventional", "filtered"),
    "Table 2, ξ̇_d dropped (`dropped`, non-paper reading) | bioinspired": ({}, "bioinspired", "dropped"),
    "Table 2, ξ̇_d dropped (`dropped`) | conventional": ({}, "conventional", "dropped"),
    "Table 2 + K3 = 15, ξ̇_d dropped | bioinspired": ({"K3": 15.0}, "bioinspired", "dropped"),
    "Table 2 + B3 = D3 = 10, ξ̇_d dropped | bioinspired": ({"B3": 10.0, "D3": 10.0}, "bioinspired", "dropped"),
    "Table 2 + A3 = 1, ξ̇_d dropped | bioinspired": ({"A3": 1.0}, "bioinspired", "dropped"),
}


def _cells(label: str) -> list[str]:
    line = next(ln for ln in CONTROLLER.splitlines() if ln.startswith(f"| {label} |"))
    return [c.strip() for c in line.strip("|").split("|")][2:]


def _num(text: str) -> float:
    return float(text.replace("*", "").replace("−", "-").replace("+", ""))


def _sig(x: float, printed: str) -> bool:
    """x equals the printed number at the printed number of significant digits."""
    digits = len(re.sub(r"[^0-9]", "", printed.split("e")[0].lstrip("-+−*0.").replace(".", ""))) or 1
    return float(f"{x:.{digits}g}") == pytest.approx(_num(printed), rel=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("label", list(ROWS))
def test_controller_stability_table_row(label):
    from quadrotor_cosim.studies.closed_loop import linear_x_axis_poles, simulate
    over, law, reading = ROWS[label]
    gains = default_gains(TABLE2)
    for k, v in over.items():
        for axis in ("phi", "theta", "psi"):
            gains[f"{k}_{axis}"] = v
    res = simulate(law, gains, 63.0, ctrl_params=ControllerParams(xi_d_dot=reading))
    diverges, rmse_all, rmse_settled, final, yaw, pole = _cells(label)
    if res["diverged"]:
        assert f"at {res['t_end']:.1f} s" in diverges and _sig(res["rmse_all"], rmse_all)
        assert rmse_settled == final == yaw == "–"
    else:
        assert diverges == "no"
        assert _sig(res["rmse_all"], rmse_all) and _sig(res["rmse_settled"], rmse_settled)
        assert _sig(res["final_pos_err"], final) and _sig(abs(res["final_yaw_err"]), yaw)
    if pole != "–":
        tau = 0.0 if reading == "dropped" else 0.1
        assert f"{max(p.real for p in linear_x_axis_poles(gains, tau)):+.3f}" == pole.replace("*", "").replace("−", "-")


def test_controller_numbers_in_the_text():
    from quadrotor_cosim.studies.closed_loop import linear_x_axis_poles, simulate
    top = max(linear_x_axis_poles(default_gains(TABLE2), 0.0), key=lambda p: (p.real, p.imag))
    _in(CONTROLLER, f"+{top.real:.3f} ± {abs(top.imag):.3f}j")
    _in(CONTROLLER, f"period ≈ {2 * math.pi / abs(top.imag):.1f} s")
    for tau, text in ((0.5, "τ = 0.5 s gives"), (1.0, "τ = 1 s")):
        pole = max(p.real for p in linear_x_axis_poles(default_gains(TABLE2), tau))
        _in(CONTROLLER, f"{text} {pole:+.3f}")
    conv = simulate("conventional", default_gains(TABLE2), 63.0, ctrl_params=ControllerParams(xi_d_dot="dropped"))
    _in(CONTROLLER, f"same reading tracks ({1000 * conv['rmse_settled']:.1f} mm)")
    for ratio, text in ((1.2, "a constant height offset of {} m\n(bioinspired) / {} m (conventional)"),
                        (1.05, "5 % gives {} m / {} m")):
        ez = [simulate(law, default_gains(TABLE2), 63.0, ctrl_params=ControllerParams(m=TABLE1["m"] * ratio))
              ["final_err_xyz"][2] for law in ("bioinspired", "conventional")]
        _in(CONTROLLER, text.format(*(f"{e:.2f}".replace("-", "−") for e in ez)))   # reference − true, as printed
