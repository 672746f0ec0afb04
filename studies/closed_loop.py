"""Model-level closed loop (plant core + controller core + trajectory core), no FMI.

Used by the stability investigation (docs/controller.md) and by the tests:

    python -m quadrotor_cosim.studies.closed_loop [--law L] [--published] [--xi-d-dot R] [--T 63]

Perfect state feedback, zero initial state, zero-order hold at dt, in the master's
timing contract: u_k from x_k and r(t_k), plant integrates [t_k, t_k+1].
"""
from __future__ import annotations

import argparse
import math

from quadrotor_cosim.components.common.interface import TABLE2
from quadrotor_cosim.components.controller.model import (
    XI_D_DOT_READINGS, BacksteppingModel, ControllerParams, default_gains,
)
from quadrotor_cosim.components.plant.model import QuadrotorModel, QuadrotorParams
from quadrotor_cosim.components.trajectory.model import TrajectoryModel, TrajectoryParams


def simulate(law="bioinspired", gains=None, T=63.0, dt=0.01, ctrl_params=None,
             plant_params=None, traj=None, plant_model="paper", t_settle=30.0, record=False):
    """Run the loop; return a dict of tracking metrics (and the time series if record)."""
    plant = QuadrotorModel(plant_params or QuadrotorParams(), plant_model)
    ctrl = BacksteppingModel(ctrl_params or ControllerParams(), gains, law)
    ref = TrajectoryModel(traj or TrajectoryParams())
    n = int(round(T / dt))
    s = plant.state()
    sq = [0.0] * 4          # sum of squared errors: pos norm, x, y, z (after t_settle)
    sq_all = 0.0
    cnt = cnt_all = 0
    max_after = 0.0
    max_yaw_after = 0.0
    sat_steps = 0
    rows = [] if record else None
    diverged = False
    for k in range(n + 1):
        t = k * dt
        r = ref.at(t)
        ex, ey, ez = r[0] - s[0], r[3] - s[2], r[6] - s[4]
        epsi = r[9] - s[10]
        e2 = ex * ex + ey * ey + ez * ez
        if not math.isfinite(e2) or e2 > 1e8:
            diverged = True
            break
        sq_all += e2
        cnt_all += 1
        if t >= t_settle:
            sq[0] += e2
            sq[1] += ex * ex
            sq[2] += ey * ey
            sq[3] += ez * ez
            cnt += 1
            max_after = max(max_after, math.sqrt(e2))
            max_yaw_after = max(max_yaw_after, abs(epsi))
        if k == n:
            break
        u = ctrl.compute(r, s)
        sat_steps += u[12] > 0.0
        if record:
            rows.append((t,) + tuple(s) + tuple(r) + tuple(u))
        ctrl.advance(dt)
        s = plant.step(dt, u[0], u[1], u[2], u[3])
    out = {
        "law": law, "diverged": diverged, "t_end": t,
        "rmse_all": math.sqrt(sq_all / max(cnt_all, 1)),
        "rmse_settled": math.sqrt(sq[0] / cnt) if cnt else float("nan"),
        "rmse_xyz_settled": tuple(math.sqrt(q / cnt) for q in sq[1:]) if cnt else None,
        "max_after_settle": max_after, "max_yaw_after_settle": max_yaw_after,
        "final_pos_err": math.sqrt(e2) if not diverged else float("inf"),
        "final_err_xyz": (ex, ey, ez), "final_yaw_err": epsi,
        "saturated_steps": sat_steps,
    }
    if record:
        out["rows"] = rows
    return out


def linear_x_axis_poles(gains=None, tau_xi_d=0.1, g=9.81):
    """Poles of the x/pitch cascade linearised about hover (small errors, so the shunting
    models are linear, dV/dt = -A V + B e; small angles, x_ddot = g theta, theta_d = U_x/g).

    State: x, vx, Vs1_x, Vs2_x, theta, theta_dot, Vs3_theta, Vs4_theta, filter state q.
    tau_xi_d = 0: xi_d_dot dropped from alpha2 (eq 36). Numpy; not in any hot path.
    """
    import numpy as np
    G = default_gains(TABLE2)
    if gains:
        G.update(gains)
    A1, B1, K1 = G["A1_x"], G["B1_x"], G["K1_x"]
    A2, B2, K2 = G["A2_x"], G["B2_x"], G["K2_x"]
    A3, B3, K3 = G["A3_theta"], G["B3_theta"], G["K3_theta"]
    A4, B4, K4 = G["A4_theta"], G["B4_theta"], G["K4_theta"]
    n = 9
    E = np.eye(n)
    e = -E[0]                                   # e_p = 0 - x (eq 19)
    V1d = -A1 * E[2] + B1 * e                   # eq 16, linear part
    ev = -E[1] + K1 * E[2]                      # eq 22, 24
    V2d = -A2 * E[3] + B2 * ev
    Ux = K1 * V1d + e + K2 * E[3]               # eq 27
    thd = Ux / g                                # eq 31, small angle
    ew = thd - E[4]                             # eq 33
    V3d = -A3 * E[6] + B3 * ew
    if tau_xi_d > 0.0:
        d = (thd - E[8]) / tau_xi_d
        qd = d
    else:
        d = np.zeros(n)
        qd = -E[8]
    emu = d + K3 * E[6] - E[5]                  # eq 36, 38
    V4d = -A4 * E[7] + B4 * emu
    thdd = K3 * V3d + ew + K4 * E[7]            # eq 42 row theta
    M = np.zeros((n, n))
    M[0, 1] = 1.0
    M[1, 4] = g
    M[2], M[3], M[5], M[6], M[7], M[8] = V1d, V2d, thdd, V3d, V4d, qd
    M[4, 5] = 1.0
    return np.linalg.eigvals(M)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--law", default="bioinspired")
    ap.add_argument("--published", action="store_true", help="Table 2 gains literally")
    ap.add_argument("--T", type=float, default=63.0)
    ap.add_argument("--xi-d-dot", default="difference", choices=XI_D_DOT_READINGS,
                    help="reading of xi_d_dot in eq 36")
    ap.add_argument("--tau", type=float, default=0.1,
                    help="xi_d_dot filter time constant (--xi-d-dot filtered; linear poles)")
    ap.add_argument("--set", nargs="*", default=[], help="gain overrides NAME=VALUE")
    a = ap.parse_args()
    gains = default_gains(TABLE2) if a.published else default_gains()
    for kv in a.set:
        k, v = kv.split("=")
        gains[k] = float(v)
    res = simulate(a.law, gains, a.T, ctrl_params=ControllerParams(tau_xi_d=a.tau,
                                                                 xi_d_dot=a.xi_d_dot))
    for k, v in res.items():
        print(f"{k:22s} {v}")
    poles = linear_x_axis_poles(gains, a.tau)
    print(f"{'linear max Re(pole)':22s} {max(p.real for p in poles):.4f} 1/s")


if __name__ == "__main__":
    main()
