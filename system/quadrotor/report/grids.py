"""Sensitivity grids: every free constant that decides a verdict, varied, and shown (issue 25
item 2). Nothing here is fitted: the verdicts above them use the defaults, and a cell that
matches the paper at another setting is reported as that, never as a reproduction.

* ``table4``: the disturbance scale (0 = Table 3's noise only, x1, the hypothesis x2, the printed
  x4) x the ASIF's gamma (both rules) and the KF: the velocity and rate RMSE of Tables 3 and 4.
* ``mass``: the controller's mass error (x0.8 .. x1.5) x the filters: Sec 4.3's aggregate.
* ``xi_d_dot``: the eq 36 readings of xi_d_dot and the dirty derivative's time constant (ours) x
  both laws: Fig 5's chattering and Figs 3-4's tracking.

A cell whose runs a main experiment already makes (same scenario, same parameters) reuses
them, with that experiment's seeds; the others run ``GRID_SEEDS`` seeds.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from quadrotor_cosim.system.project import SCENARIOS
from quadrotor_cosim.system.quadrotor import statistics as st

from .experiments import EXPERIMENTS

GRID_SEEDS = 5        # seeds per new cell (our choice: an RMSE's 95 % half-width is then about 0.6 %)
SCALES = (0.0, 1.0, 2.0, 4.0)
GAMMAS = {"asif": (3.0, 4.0, 5.0, 5.5, 6.0, 7.0, 8.0, 10.0), "asif_switching": (3.0, 5.5, 8.0)}
GAMMA_DEFAULT = 5.5   # the ASIF FMU's default (docs/filter.md, 'ASIF constants')
MASS_FACTORS = (0.8, 1.1, 1.2, 1.5)
MASS_TRUE = 0.486     # Table 1
MASS_GAMMAS = (3.0, 5.5, 8.0)
TAUS = (0.02, 0.05, 0.1, 0.2, 0.5)
TAU_DEFAULT = 0.1     # tau_xi_d's default (docs/controller.md 2.4)


@dataclass(frozen=True)
class Cell:
    """One setting of one grid: ``side`` is the filter or law, ``setting`` what is varied."""
    grid: str
    key: str
    side: str
    setting: dict = field(hash=False)
    scenario: str = ""
    parameters: dict = field(default_factory=dict, hash=False)
    reuse: tuple | None = None      # (experiment, variant) whose runs these are

    @property
    def job(self) -> str:
        return f"grid_{self.grid}:{self.key}"


def _table4_cells() -> list[Cell]:
    out = []
    for scale in SCALES:
        nominal = scale == 0.0
        exp = "table3" if nominal else "table4"
        files = EXPERIMENTS[exp]
        scale_par = {} if nominal else {"disturbance": {"scale": scale}}
        ref = scale in (0.0, 4.0)
        out.append(Cell("table4", f"scale={scale:g},kf", "kf", {"scale": scale}, files["kf"], scale_par,
                        (exp, "kf") if ref else None))
        for side, gammas in GAMMAS.items():
            for g in gammas:
                par = {**scale_par, "filter": {"gamma": g}}
                out.append(Cell("table4", f"scale={scale:g},{side},gamma={g:g}", side, {"scale": scale, "gamma": g},
                                files[side], par, (exp, side) if ref and g == GAMMA_DEFAULT else None))
    return out


def _mass_cells() -> list[Cell]:
    out = []
    files = EXPERIMENTS["mass_error"]
    for f in MASS_FACTORS:
        ref = f == 1.2
        par = {"controller": {"m": round(MASS_TRUE * f, 6)}}
        out.append(Cell("mass", f"m={f:g},kf", "kf", {"mass_factor": f}, files["kf"], par,
                        ("mass_error", "kf") if ref else None))
        for g in MASS_GAMMAS:
            out.append(Cell("mass", f"m={f:g},asif,gamma={g:g}", "asif", {"mass_factor": f, "gamma": g}, files["asif"],
                            {**par, "filter": {"gamma": g}}, ("mass_error", "asif") if ref and g == GAMMA_DEFAULT else None))
        out.append(Cell("mass", f"m={f:g},asif_switching", "asif_switching", {"mass_factor": f, "gamma": GAMMA_DEFAULT},
                        files["asif_switching"], par, ("mass_error", "asif_switching") if ref else None))
    return out


def _xi_cells() -> list[Cell]:
    out = []
    for law in ("bioinspired", "conventional"):
        out.append(Cell("xi_d_dot", f"difference,{law}", law, {"reading": "difference"}, reuse=("noise", law)))
        for tau in TAUS:
            reuse = ("noise_filtered", law) if tau == TAU_DEFAULT else None
            out.append(Cell("xi_d_dot", f"filtered,tau={tau:g},{law}", law, {"reading": "filtered", "tau": tau},
                            EXPERIMENTS["noise"][law], {"controller": {"xi_d_dot": "filtered", "tau_xi_d": tau}}, reuse))
        out.append(Cell("xi_d_dot", f"dropped,{law}", law, {"reading": "dropped"}, reuse=("noise_dropped", law)))
    return out


CELLS = {"table4": _table4_cells(), "mass": _mass_cells(), "xi_d_dot": _xi_cells()}


def grid_seeds(seeds: list[int]) -> list[int]:
    """The seeds of a new cell: the first GRID_SEEDS of the report's."""
    return list(seeds[:GRID_SEEDS])


def grid_jobs(seeds: list[int]) -> dict:
    """{job name: statistics.Job} of every cell the main experiments do not already run."""
    gs = tuple(grid_seeds(seeds))
    return {c.job: st.Job(SCENARIOS / c.scenario, gs, c.parameters)
            for cells in CELLS.values() for c in cells if c.reuse is None}


def collect(raw: dict, data: dict, seeds: list[int]) -> dict:
    """{grid: {cell key: [flat metrics or None per seed]}}: a reused cell's list is the
    experiment's (data from experiments.collect)."""
    gs = grid_seeds(seeds)
    return {g: {c.key: (data[c.reuse[0]][c.reuse[1]] if c.reuse else [raw[c.job].get(s) for s in gs])
                for c in cells} for g, cells in CELLS.items()}


def cell(grid: str, key: str) -> Cell:
    return next(c for c in CELLS[grid] if c.key == key)
