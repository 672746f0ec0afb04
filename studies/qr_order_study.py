"""Which order of the 12 Q/R entries reproduces Table 3?  And the Table 4 direction.

    python -m quadrotor_cosim.studies.qr_order_study            # all tables (about a minute)
    python -m quadrotor_cosim.studies.qr_order_study --quick    # 2 seeds instead of 5

Truth: the plant core (components/plant/model.py, 'paper' model eq 13, RK4) flown
along the Sec 4 helix from the zero initial state by a simple stabilising
controller of this script (PD position loop with feedback-linearised thrust and
desired angles, PD attitude loop with feedback-linearised torques, on the *true*
state, so both filters see the same trajectory). Process noise w ~ N(0, Q) is
added to the 12 states once per step (plant ``w`` argument), the measurement is
z = x + v, v ~ N(0, R), Q = R (Sec 4.1). dt = 0.01 s, 63 s (6300 steps).
The filter input u_k (eq 48) is the controller's commanded acceleration
(``cmd``, what the project's FMUs receive) or, as a check, the exact
deterministic increment of the plant over the step (``exact``).

RMSE is over all 6300 posterior estimates (the transient from the zero state
included), averaged over seeds; x1e-4 like the paper.
"""
from __future__ import annotations

import argparse
import math
import random

from quadrotor_cosim.components.common.interface import SEC41_LIST, STATE_NAMES
from quadrotor_cosim.components.filter.model import N, DiagonalFilter, riccati_steady_state
from quadrotor_cosim.components.plant.model import QuadrotorModel, QuadrotorParams
from quadrotor_cosim.system.quadrotor.paper import TABLE3, TABLE4

DT = 0.01
T_END = 63.0

def _by_names(names, values):
    d = dict(zip(names, values))
    return tuple(1e-6 * d[n] for n in STATE_NAMES)


ROT_FIRST = ("phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot",
             "x", "vx", "y", "vy", "z", "vz")
ROT_FIRST_PSI = ("psi", "psi_dot", "phi", "phi_dot", "theta", "theta_dot",
                 "x", "vx", "y", "vy", "z", "vz")
GROUPED = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi",
           "phi_dot", "theta_dot", "psi_dot")

CANDIDATES = {
    "A literal (state order)": _by_names(STATE_NAMES, SEC41_LIST),
    "B notes: pos 1, vel 10, ang 0.1, rate 1": _by_names(
        STATE_NAMES, (1, 10, 1, 10, 1, 10, 0.1, 1, 0.1, 1, 0.1, 1)),
    "C list on (phi,..,psi_dot, x,..,vz)": _by_names(ROT_FIRST, SEC41_LIST),
    "D list on (psi,..,theta_dot, x,..,vz)": _by_names(ROT_FIRST_PSI, SEC41_LIST),
    "E list on (x,y,z,vx,vy,vz,ang,rates)": _by_names(GROUPED, SEC41_LIST),
}


# ---------------------------------------------------------------------- reference, controller
def helix(t):
    s, c = math.sin(0.1 * t), math.cos(0.1 * t)
    pos = (1.0 + 8.0 * s, -8.0 + 8.0 * c, 2.0 + 0.2 * t)
    vel = (0.8 * c, -0.8 * s, 0.2)
    acc = (-0.08 * s, -0.08 * c, 0.0)
    return pos, vel, acc, 0.2


def hover(t):
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0


class SimpleController:
    """PD + feedback linearisation on eq 13 (study only; not the paper's BBSMC)."""

    def __init__(self, p: QuadrotorParams, wn_pos=1.0, wn_att=10.0, wn_yaw=2.0):
        # yaw is slow on purpose: k_p is small, a fast yaw loop saturates the rotors (eq 15)
        self.p = p
        self.kp, self.kd = wn_pos * wn_pos, 2.0 * wn_pos
        self.ka, self.kb = wn_att * wn_att, 2.0 * wn_att
        self.ky, self.kyd = wn_yaw * wn_yaw, 2.0 * wn_yaw

    def __call__(self, t, s, ref, om_bar):
        p = self.p
        (xd, yd, zd), (vxd, vyd, vzd), (axd, ayd, azd), psid = ref(t)
        x, vx, y, vy, z, vz, phi, dphi, th, dth, psi, dpsi = s
        ax = axd + self.kd * (vxd - vx) + self.kp * (xd - x)
        ay = ayd + self.kd * (vyd - vy) + self.kp * (yd - y)
        az = azd + self.kd * (vzd - vz) + self.kp * (zd - z)
        # thrust vector incl. drag and gravity compensation (eq 13 rows 1-3)
        fx = ax + p.c_dx / p.m * vx
        fy = ay + p.c_dy / p.m * vy
        fz = az + p.c_dz / p.m * vz + p.g
        cps, sps = math.cos(psi), math.sin(psi)
        phid = math.atan2(fx * sps - fy * cps, math.hypot(fx * cps + fy * sps, fz))
        thd = math.atan2(fx * cps + fy * sps, fz)
        U1 = p.m * fz / max(math.cos(phi) * math.cos(th), 0.2)
        a_phi = self.ka * (phid - phi) - self.kb * dphi
        a_th = self.ka * (thd - th) - self.kb * dth
        a_psi = self.ky * (psid - psi) - self.kyd * dpsi
        Ixx, Iyy, Izz = p.Ixx, p.Iyy, p.Izz
        gyro = p.Ir * om_bar
        t_r = Ixx * (a_phi - (Iyy - Izz) / Ixx * dth * dpsi + gyro / Ixx * dth + p.k_dx / Ixx * dphi ** 2)
        t_p = Iyy * (a_th - (Izz - Ixx) / Iyy * dphi * dpsi + gyro / Iyy * dphi + p.k_dy / Iyy * dth ** 2)
        t_y = Izz * (a_psi - (Ixx - Iyy) / Izz * dphi * dth + p.k_dz / Izz * dpsi ** 2)
        return (U1, t_r, t_p, t_y), (ax, ay, az, a_phi, a_th, a_psi)


class ProjectController:
    """The project's BBSMC core (components/controller/model.py, Table 2 defaults) and the
    project's trajectory core, on the true state. Imported by name at run time so that the
    filter FMUs do not pack the controller and trajectory packages (system/build.py packs
    every package named in a ``components.<pkg>`` import of this folder)."""

    def __init__(self, p: QuadrotorParams):
        import importlib
        cm = importlib.import_module("components." + "controller.model")
        tm = importlib.import_module("components." + "trajectory.model")
        self.ctrl = cm.BacksteppingModel(cm.ControllerParams(), None, "bioinspired")
        self.ref = tm.TrajectoryModel(tm.TrajectoryParams())

    def __call__(self, t, s, ref, om_bar):
        u = self.ctrl.compute(self.ref.at(t), s)
        self.ctrl.advance(DT)
        return (u[0], u[1], u[2], u[3]), tuple(u[4:10])


CONTROLLERS = {"pd": SimpleController, "bbsmc": ProjectController}


def disturbance(t, scale):
    if scale == 0.0:
        return (0.0,) * 6
    st, ct = math.sin(t), math.cos(t)
    # Sec 4.2 (d_x, d_y, d_z, d_phi, d_theta, d_psi), times scale (Table 4: 4)
    return tuple(scale * v for v in (0.1 * st, 0.1 * st, 0.1 * ct, 0.4, 0.4, 0.4 * st))


# ---------------------------------------------------------------------- truth and filters
def simulate_truth(Q, R, seed, ref=helix, d_scale=0.0, t_end=T_END, start_state=None,
                   controller="pd"):
    """Closed loop on the true state. Returns (truth, z, u_cmd, u_exact) lists per step."""
    rng = random.Random(seed)
    p = QuadrotorParams()
    plant = QuadrotorModel(p, "paper", start_state, substeps=4)
    ctl = CONTROLLERS[controller](p)
    sq = [math.sqrt(q) for q in Q]
    sr = [math.sqrt(r) for r in R]
    n_steps = int(round(t_end / DT))
    truth, zs, ucmd, uex = [], [], [], []
    s = plant.state()
    for k in range(n_steps):
        t = k * DT
        zs.append(tuple(a + rng.gauss(0.0, b) for a, b in zip(s, sr)))
        truth.append(s)
        w1, w2, w3, w4 = plant.rotor
        (U1, tr, tp, ty), acc = ctl(t, s, ref, w1 - w2 + w3 - w4)
        d = disturbance(t, d_scale)
        s_det = plant.step(DT, U1, tr, tp, ty, d)          # deterministic step
        uex.append(tuple((s_det[j] - s[j]) / DT for j in (1, 3, 5, 7, 9, 11)))
        ucmd.append(acc)
        w = [rng.gauss(0.0, b) for b in sq]
        plant.s = tuple(a + b for a, b in zip(s_det, w))  # process noise once per step
        s = plant.state()
    return truth, zs, ucmd, uex


def random_walk_truth(Q, R, seed, t_end=T_END):
    """The filter's own model, no plant: rates x_{k+1} = x_k + w_k (u = 0), positions and
    angles x_{k+1} = x_k + dt * rate_k + w_k (eq 49 with the true rate); z = x + v."""
    rng = random.Random(seed)
    n_steps = int(round(t_end / DT))
    s = [0.0] * N
    truth, zs, u = [], [], []
    for _ in range(n_steps):
        truth.append(tuple(s))
        zs.append(tuple(a + rng.gauss(0.0, math.sqrt(r)) for a, r in zip(s, R)))
        u.append((0.0,) * 6)
        inc = [s[i + 1] * DT if i % 2 == 0 else 0.0 for i in range(N)]
        s = [a + b + rng.gauss(0.0, math.sqrt(q)) for a, b, q in zip(s, inc, Q)]
    return truth, zs, u


def run_filter(truth, zs, us, Q, R, adaptive, x0=None, P0=None, **kw):
    """Return (per-state RMSE tuple, switched-steps per state)."""
    f = DiagonalFilter(Q, R, x0 if x0 is not None else (0.0,) * N,
                       P0 if P0 is not None else R, adaptive=adaptive, **kw)
    se = [0.0] * N
    for xt, z, u in zip(truth, zs, us):
        post = f.step(z, u, DT)
        xe = post.x
        for i in range(N):
            d = xe[i] - xt[i]
            se[i] += d * d
    n = len(truth)
    return tuple(math.sqrt(v / n) for v in se), tuple(f.switch_count)


def closed_form_rmse(Q, R):
    return tuple(math.sqrt(riccati_steady_state(q, r)[2]) for q, r in zip(Q, R))


def _fmt(v):
    return f"{v * 1e4:6.2f}"


def _mean(rows):
    return tuple(sum(r[i] for r in rows) / len(rows) for i in range(N))


# ---------------------------------------------------------------------- studies
def order_study(seeds, umode="cmd", controller="pd", names=None):
    print(f"\n## Table 3 reproduction: RMSE x1e-4 per state, KF, helix closed loop, u = {umode}, "
          f"{len(seeds)} seeds, controller {controller}\n")
    cands = {n: q for n, q in CANDIDATES.items() if names is None or n in names}
    header = "| candidate | " + " | ".join(STATE_NAMES) + " | max rel. dev. from Table 3 |"
    print(header)
    print("|" + "---|" * (N + 2))
    print("| Table 3 | " + " | ".join(f"{TABLE3[n]:.2f}" for n in STATE_NAMES) + " | - |")
    results = {}
    for name, Q in cands.items():
        rows, rows_a, sw_a = [], [], []
        for seed in seeds:
            truth, zs, ucmd, uex = simulate_truth(Q, Q, seed, controller=controller)
            us = ucmd if umode == "cmd" else uex
            rows.append(run_filter(truth, zs, us, Q, Q, False)[0])
            ra, sw = run_filter(truth, zs, us, Q, Q, True)
            rows_a.append(ra)
            sw_a.append(sum(sw))
        m = _mean(rows)
        ma = _mean(rows_a)
        results[name] = (m, ma, sw_a)
        dev = max(abs(m[i] * 1e4 - TABLE3[n]) / TABLE3[n] for i, n in enumerate(STATE_NAMES))
        print(f"| {name} | " + " | ".join(_fmt(v).strip() for v in m) + f" | {dev * 100:.0f} % |")
    print("\nclosed-form steady-state KF RMSE sqrt(K r) for the same candidates:\n")
    print("| candidate | " + " | ".join(STATE_NAMES) + " |")
    print("|" + "---|" * (N + 1))
    for name, Q in cands.items():
        print(f"| {name} | " + " | ".join(_fmt(v).strip() for v in closed_form_rmse(Q, Q)) + " |")
    print("\nASIF vs KF on the same runs (nominal, no disturbance):\n")
    print("| candidate | max abs. RMSE difference ASIF-KF | ASIF switched channel-steps per run |")
    print("|---|---|---|")
    for name, (m, ma, sw) in results.items():
        diff = max(abs(a - b) for a, b in zip(m, ma))
        print(f"| {name} | {diff:.3e} | {', '.join(map(str, sw))} |")
    return results


def trajectory_study(seeds, cand="B notes: pos 1, vel 10, ang 0.1, rate 1"):
    Q = CANDIDATES[cand]
    print(f"\n## RMSE depends on q, r, not on the trajectory (candidate {cand}, KF, x1e-4, "
          f"{len(seeds)} seeds)\n")
    print("| truth | " + " | ".join(STATE_NAMES) + " |")
    print("|" + "---|" * (N + 1))
    cases = []
    rows = [run_filter(*simulate_truth(Q, Q, s)[:3], Q, Q, False)[0] for s in seeds]
    cases.append(("helix closed loop, u = cmd", _mean(rows)))
    rows = []
    for s in seeds:
        tr, zs, _, uex = simulate_truth(Q, Q, s)
        rows.append(run_filter(tr, zs, uex, Q, Q, False)[0])
    cases.append(("helix closed loop, u = exact", _mean(rows)))
    hover_state = (0.0,) * N
    rows = [run_filter(*simulate_truth(Q, Q, s, ref=hover, start_state=hover_state)[:3],
                       Q, Q, False)[0] for s in seeds]
    cases.append(("hover at origin, u = cmd", _mean(rows)))
    rows = [run_filter(*random_walk_truth(Q, Q, s), Q, Q, False)[0] for s in seeds]
    cases.append(("pure random walk (no plant)", _mean(rows)))
    cases.append(("closed form sqrt(K r)", closed_form_rmse(Q, Q)))
    for name, m in cases:
        print(f"| {name} | " + " | ".join(_fmt(v).strip() for v in m) + " |")


def table4_study(seeds, cand, gamma=None, window=None, controller="pd"):
    Q = CANDIDATES[cand]
    kw = {}
    if gamma is not None:
        kw["gamma"] = gamma
    if window is not None:
        kw["window"] = window
    print(f"\n## Table 4 check: disturbances x4, u = cmd (no d), candidate {cand}, "
          f"{len(seeds)} seeds, rule {kw or 'defaults'}, controller {controller}\n")
    rk, ra, sw = [], [], []
    for s in seeds:
        tr, zs, ucmd, _ = simulate_truth(Q, Q, s, d_scale=4.0, controller=controller)
        rk.append(run_filter(tr, zs, ucmd, Q, Q, False)[0])
        a, c = run_filter(tr, zs, ucmd, Q, Q, True, **kw)
        ra.append(a)
        sw.append(c)
    mk, ma = _mean(rk), _mean(ra)
    msw = _mean(sw)
    n_steps = int(round(T_END / DT))
    print("| state | ASIF | KF | ASIF < KF | paper ASIF | paper KF | ASIF switched share |")
    print("|---|---|---|---|---|---|---|")
    for i, n in enumerate(STATE_NAMES):
        pa, pk = TABLE4["asif"][n], TABLE4["kf"][n]
        print(f"| {n} | {ma[i] * 1e4:.2f} | {mk[i] * 1e4:.2f} | {'yes' if ma[i] < mk[i] else 'no'} "
              f"| {pa} | {pk} | {msw[i] / n_steps * 100:.1f} % |")
    return mk, ma


def rule_sensitivity(seeds, cand="B notes: pos 1, vel 10, ang 0.1, rate 1",
                     rules=((3.89, 1), (5.5, 1), (3.89, 20), (5.5, 20), (5.5, 50))):
    """Nominal false switches and Table 4 RMSE (velocities, rates) for several (gamma, window)."""
    Q = CANDIDATES[cand]
    nominal = [random_walk_truth(Q, Q, 100 + s) for s in seeds]
    dist = [simulate_truth(Q, Q, s, d_scale=4.0)[:3] for s in seeds]
    rates = [i for i in range(N) if i % 2 == 1]
    print(f"\n## Adaptive rule sensitivity (candidate {cand}, {len(seeds)} seeds)\n")
    print("nominal: the filter's own model (random walk), switched channel-steps per 6300-step run; "
          "Table 4: RMSE x1e-4 under disturbances x4\n")
    print("| gamma | window | two-sided tail p | nominal switches/run | "
          + " | ".join(STATE_NAMES[i] for i in rates) + " |")
    print("|" + "---|" * (4 + len(rates)))
    kf = _mean([run_filter(*d, Q, Q, False)[0] for d in dist])
    print("| KF | - | - | - | " + " | ".join(f"{kf[i] * 1e4:.1f}" for i in rates) + " |")
    for gamma, window in rules:
        sw = [sum(run_filter(*nm, Q, Q, True, gamma=gamma, window=window)[1]) for nm in nominal]
        m = _mean([run_filter(*d, Q, Q, True, gamma=gamma, window=window)[0] for d in dist])
        from quadrotor_cosim.components.filter.model import gaussian_two_sided_tail
        print(f"| {gamma} | {window} | {gaussian_two_sided_tail(gamma):.1e} | "
              f"{sum(sw) / len(sw):.2f} | " + " | ".join(f"{m[i] * 1e4:.1f}" for i in rates) + " |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="2 seeds instead of 5")
    ap.add_argument("--bbsmc", action="store_true",
                    help="also run Table 3 (A, B) and Table 4 with the project's BBSMC controller")
    args = ap.parse_args(argv)
    seeds = list(range(2 if args.quick else 5))
    if args.bbsmc:
        ab = ("A literal (state order)", "B notes: pos 1, vel 10, ang 0.1, rate 1")
        order_study(seeds, "cmd", "bbsmc", ab)
        table4_study(seeds, ab[1], controller="bbsmc")
        table4_study(seeds, ab[0], controller="bbsmc")
        return
    order_study(seeds, "cmd")
    order_study(seeds, "exact")
    trajectory_study(seeds)
    table4_study(seeds, "B notes: pos 1, vel 10, ang 0.1, rate 1")
    table4_study(seeds, "A literal (state order)")
    rule_sensitivity(seeds[:3])


if __name__ == "__main__":
    main()
