"""Kalman filter and adaptive sliding innovation filter (ASIF), paper eq 48-57, no FMI.

State order (the paper's P, eq 51, and the plant interface):
    x, vx, y, vy, z, vz, phi, phi_dot, theta, theta_dot, psi, psi_dot

Model of the paper (eq 49-51): A = I12, B = dt, C = I12, input u_k of eq 48:

* position/angle rows (x, y, z, phi, theta, psi): u = the *estimated* rate of
  the posterior (vx, vy, vz, phi_dot, theta_dot, psi_dot), treated as a known input;
* rate rows: u = the controller's commanded acceleration (acc_cmd_*).

Decoupling: with A = I, C = I and diagonal Q, R and P0, eq 50 (P- = P + Q) and
eq 54 (Joseph form) keep P diagonal for ever, the innovation covariance eq 55
is diagonal, and every gain is diagonal. The 12x12 problem is therefore 12
scalar filters for the covariance and the gain; the means couple only one way
(a position prior uses its rate posterior through u). :class:`DiagonalFilter`
is that scalar form in plain float arithmetic (the hot path);
:func:`full_update` / :func:`full_predict` are the general matrix form
(numpy, any P, Q, R, C with full column rank) kept as the reference and used
by the tests to check that the two agree.

ASIF gain (eq 52, 55-57 as reconstructed in docs/filter.md; the copy is
garbled): per channel i with prior variance P_i, innovation e_i = z_i - x_i,
S_i = P_i + R_i (eq 55), the SIF gain (Gadsden & Al-Shabi 2020)

    K_i = sat(|e_i| / rho_i)                   (eq 52 / 57, sat to [0, 1])

with one of two boundary-layer rules (parameter ``rule``, :data:`RULES`):

* ``"variable_boundary"`` (default; the variable boundary layer of Gadsden &
  Habibi's SVSF-VBL, 2013, on the adaptive boundary of eq 55-56):

      rho_opt_i = S_i / (S_i - R_i) * |e_i|    (eq 56; |e_i| / rho_opt_i = P_i / S_i, the KF gain)
      rho_i     = min(rho_opt_i, rho_fixed_i)  (SVSF-VBL: the fixed limit beyond it)

  so K_i = max(P_i / S_i, |e_i| / rho_fixed_i), clipped to 1: the Kalman
  gain while |e_i| <= K_i rho_fixed_i, rising continuously to 1 beyond.
  rho_fixed_i = gamma sqrt(S_i,ss) / K_i,ss from the channel's steady state
  (:func:`fixed_boundary`, docs/filter.md): at steady state the gain leaves
  the KF's where |e_i| exceeds gamma innovation standard deviations.
* ``"switching"`` (the project's earlier rule, not from the literature):
  rho_i of eq 56 (the KF gain) unless |nu_i| > gamma or the windowed mean
  |sum of the last N nu_i| / sqrt(N) > gamma (nu_i = e_i / sqrt(S_i)), where
  the boundary collapses and K_i = 1 (the saturated SIF gain C+).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..common.interface import (
    POSITION_INDEX, RATE_INDEX, SEC41_VARIANCES, STATE_NAMES,
)

N = len(STATE_NAMES)
POS_IDX = POSITION_INDEX   # x, y, z, phi, theta, psi
RATE_IDX = RATE_INDEX      # their rates; acc_cmd_* drive these rows

# Sec 4.1 list, mapped literally onto the state order (see docs/filter.md for the order study)
Q_DEFAULT = SEC41_VARIANCES
R_DEFAULT = Q_DEFAULT
P0_DEFAULT = Q_DEFAULT

# ASIF boundary-layer rules, in declaration order (FMI Enumeration values 1..n)
RULES = ("variable_boundary", "switching")
RULE_DEFAULT = "variable_boundary"
# ASIF constants (docs/filter.md "ASIF constants"): gamma in innovation standard deviations
GAMMA_DEFAULT = 5.5
WINDOW_DEFAULT = 20     # samples, switching rule only
WINDOW_MAX = 1000       # samples; bounds the window ring (fixed-size in the C core)

_X_LIMIT = 1e300     # predicted means are clamped here so no finite input yields inf - inf
_NU_LIMIT = 1e6      # normalised innovations are clipped here inside the window sum


def _par_name(prefix: str, state: str) -> str:
    """FMU parameter name of a per-state vector entry (Q_vx, x0 -> vx_0)."""
    return f"{state}_0" if prefix == "x0" else f"{prefix}_{state}"


def gaussian_two_sided_tail(gamma: float) -> float:
    """P(|nu| > gamma) for nu ~ N(0, 1)."""
    return math.erfc(gamma / math.sqrt(2.0))


def riccati_steady_state(q: float, r: float):
    """Closed-form steady state of the scalar random-walk KF (A = C = 1).

    Returns (P_prior, K, P_posterior): P- solves P-^2 - q P- - q r = 0.
    """
    p_prior = 0.5 * (q + math.sqrt(q * q + 4.0 * q * r))
    k = p_prior / (p_prior + r)
    return p_prior, k, k * r


def fixed_boundary(q: float, r: float, gamma: float) -> float:
    """Fixed boundary-layer width rho_fixed of one channel [state unit] (docs/filter.md).

    gamma sqrt(S_ss) / K_ss with the channel's steady-state Kalman gain K_ss and
    innovation variance S_ss = P-_ss + r (:func:`riccati_steady_state`): at steady
    state, K_ss rho_fixed = gamma sqrt(S_ss), so the gain leaves the KF's only where
    |innovation| > gamma innovation standard deviations. q = 0: the model is exact
    for ever (K_ss = 0), rho_fixed = inf and the gain is the KF's.
    """
    p_prior, k_ss, _ = riccati_steady_state(q, r)
    if not k_ss > 0.0:
        return math.inf
    return gamma * math.sqrt(p_prior + r) / k_ss


@dataclass(frozen=True)
class Posterior:
    """Result of one measurement update (not yet committed)."""

    x: tuple            # posterior estimate (12)
    P: tuple            # posterior variances (12, the diagonal of P)
    innov: tuple        # z - C x-  (eq 51)
    nis: tuple          # innov / sqrt(S)
    gain: tuple         # diagonal of K
    switched: tuple     # bool per channel: gain above the KF's (ASIF only)
    nu_clipped: tuple   # normalised innovations as stored in the window


class DiagonalFilter:
    """12 decoupled scalar filters: KF (``adaptive=False``) or ASIF (``adaptive=True``).

    The object holds the *prior* (x-, P-) at the current time. :meth:`update`
    returns the posterior for a measurement without changing the object;
    :meth:`predict` commits a posterior and predicts over ``dt`` with the
    commanded accelerations (eq 49-50).
    """

    def __init__(self, Q=Q_DEFAULT, R=R_DEFAULT, x0=(0.0,) * N, P0=P0_DEFAULT,
                 adaptive: bool = False, gamma: float = GAMMA_DEFAULT,
                 window: int = WINDOW_DEFAULT, rule: str = RULE_DEFAULT):
        for name, v in (("Q", Q), ("R", R), ("x0", x0), ("P0", P0)):
            if len(v) != N:
                raise ValueError(f"filter: {name} must have {N} entries, got {len(v)}")
            for s_name, a in zip(STATE_NAMES, v):
                if not math.isfinite(float(a)):
                    raise ValueError(f"filter: {_par_name(name, s_name)} must be finite, got {a}")
        for prefix, v in (("Q", Q), ("P0", P0)):
            for s_name, a in zip(STATE_NAMES, v):
                if a < 0.0:
                    raise ValueError(f"filter: {_par_name(prefix, s_name)} must be >= 0, got {a}")
        for s_name, a in zip(STATE_NAMES, R):
            if a <= 0.0:
                raise ValueError(f"filter: R_{s_name} must be > 0 (S = P + R must stay "
                                 f"positive), got {a}")
        if adaptive:   # the ASIF-only parameters (the KalmanFilter FMU has none)
            if not 1 <= window <= WINDOW_MAX:
                raise ValueError(f"filter: window must be in [1, {WINDOW_MAX}], got {window}")
            if not (gamma > 0.0 and math.isfinite(gamma)):
                raise ValueError(f"filter: gamma must be a positive finite number, got {gamma}")
            if rule not in RULES:
                raise ValueError(f"filter: rule must be one of {', '.join(RULES)}, got {rule!r}")
        self.Q = tuple(float(a) for a in Q)
        self.R = tuple(float(a) for a in R)
        self.x = tuple(float(a) for a in x0)      # prior x-
        self.P = tuple(float(a) for a in P0)      # prior P- (diagonal)
        self.adaptive = bool(adaptive)
        self.gamma = float(gamma)
        self.window = int(window)
        self.rule = rule
        # ASIF gain rule: 1 = variable boundary layer, 2 = switching (RULES order)
        self._vbl = self.adaptive and rule == "variable_boundary"
        self._switching = self.adaptive and rule == "switching"
        self.rho_fixed = tuple(fixed_boundary(q, r, self.gamma) for q, r in zip(self.Q, self.R))
        # window of the last (window - 1) committed normalised innovations, per channel
        self._ring = [[0.0] * N for _ in range(max(self.window - 1, 1) if self._switching else 1)]
        self._pos = 0
        self._count = 0                 # committed samples in the ring (<= window - 1)
        self._wsum = [0.0] * N          # sum of the ring, per channel
        self._commits = 0
        self.switch_count = [0] * N     # committed steps with the rule active, per channel

    # -------------------------------------------------------------- update
    def update(self, z) -> Posterior:
        """Posterior from the prior and measurement z (eq 51-57); pure."""
        x, P, R = self.x, self.P, self.R
        vbl, switching = self._vbl, self._switching
        rho_f = self.rho_fixed
        gamma = self.gamma
        k_win = self._count + 1
        inv_sqrt_win = 1.0 / math.sqrt(k_win)
        wsum = self._wsum
        xo, Po, eo, no, go, so, co = [], [], [], [], [], [], []
        for i in range(N):
            xi = x[i]
            pi = P[i]
            ri = R[i]
            zi = z[i]
            e = zi - xi                                    # eq 51: innovation, C = I
            s = pi + ri                                    # eq 55: S = C P- C^T + R
            nu = e / math.sqrt(s)
            if vbl:
                k = pi / s                                 # eq 56-57: |z~| / rho_opt = P-/S
                kb = abs(e) / rho_f[i]                     # SIF gain on the fixed boundary
                active = kb > k                            # SVSF-VBL: rho = min(rho_opt, rho_fixed)
                if active:
                    k = kb if kb < 1.0 else 1.0            # eq 52: sat
                nuc = nu
            elif switching:
                ae = abs(e)
                if pi <= 0.0:
                    k = 0.0                                # P- = 0: prediction exact, K = 0
                elif ae > 0.0 and ae < math.inf:
                    rho = s / pi * ae                      # eq 56: S (S - R)^-1 |z~|
                    k = ae / rho                           # eq 57: |z~| rho^-1
                    if k > 1.0:                            # eq 52: sat
                        k = 1.0
                else:
                    k = pi / s                             # limit of eq 56-57 as |z~| -> 0
                nuc = nu if -_NU_LIMIT < nu < _NU_LIMIT else math.copysign(_NU_LIMIT, nu)
                active = (abs(nu) > gamma
                          or abs(wsum[i] + nuc) * inv_sqrt_win > gamma)
                if active:
                    k = 1.0                                # boundary collapses: sat = 1, K = C+
            else:
                k = pi / s                                 # Kalman gain P- C^T S^-1
                nuc = nu
                active = False
            if k == 1.0:
                xp = zi                                    # eq 53 with K = 1: x+ = z
                pp = ri                                    # eq 54 with K = 1: P+ = R
            else:
                xp = (1.0 - k) * xi + k * zi               # eq 53: x- + K z~ (convex form)
                om = 1.0 - k
                pp = om * om * pi + k * k * ri             # eq 54: Joseph form
            xo.append(xp)
            Po.append(pp)
            eo.append(e)
            no.append(nu)
            go.append(k)
            so.append(active)
            co.append(nuc)
        return Posterior(tuple(xo), tuple(Po), tuple(eo), tuple(no), tuple(go), tuple(so), tuple(co))

    # -------------------------------------------------------------- predict
    def predict(self, post: Posterior, acc, dt: float) -> None:
        """Commit ``post`` and predict over dt (eq 48-50): x- = x + dt u, P- = P + Q."""
        xp = post.x
        a = acc
        Q = self.Q
        L = _X_LIMIT
        u = (xp[1], a[0], xp[3], a[1], xp[5], a[2],
             xp[7], a[3], xp[9], a[4], xp[11], a[5])       # eq 48
        xn = []
        for i in range(N):
            v = xp[i] + dt * u[i]                           # eq 49: A = I, B = dt
            if not -L <= v <= L:
                v = L if v > 0.0 else -L
            xn.append(v)
        self.x = tuple(xn)
        self.P = tuple(p + q for p, q in zip(post.P, Q))    # eq 50: A P A^T + Q, A = I
        if self.adaptive:
            for i, s in enumerate(post.switched):
                if s:
                    self.switch_count[i] += 1
        if self._switching:
            self._commit_window(post)

    def _commit_window(self, post: Posterior) -> None:
        cap = self.window - 1
        if cap <= 0:
            return
        nus = post.nu_clipped
        ring = self._ring
        slot = ring[self._pos]
        wsum = self._wsum
        if self._count == cap:
            for i in range(N):
                wsum[i] += nus[i] - slot[i]
        else:
            for i in range(N):
                wsum[i] += nus[i]
            self._count += 1
        ring[self._pos] = list(nus)
        self._pos = (self._pos + 1) % cap
        self._commits += 1
        if self._commits % 1000 == 0:   # remove round-off drift of the running sums
            for i in range(N):
                acc = 0.0                   # plain sequential sum: the C core's order
                for r in ring[:self._count]:
                    acc += r[i]
                wsum[i] = acc

    def step(self, z, acc, dt: float) -> Posterior:
        """Convenience: update with z, then commit and predict over dt."""
        post = self.update(z)
        self.predict(post, acc, dt)
        return post


# ---------------------------------------------------------------------- full matrix form
def full_update(x_prior, P_prior, z, R, C=None, adaptive=False, switched=None,
                rho_fixed=None):
    """General form of eq 51-57 (numpy). Returns (x+, P+, K, innovation, S).

    The KF is ``adaptive=False``. For the ASIF the gain is
    K = C+ diag(sat(|z~| / rho)) with rho_opt = S (S - R)^-1 |z~| (eq 56-57, using
    the diagonal of S (S - R)^-1, exact when it is diagonal); where |z~| = 0 the
    limit is used. ``rho_fixed`` (variable boundary rule): rho = min(rho_opt,
    rho_fixed) per measurement (SVSF-VBL). ``switched`` (switching rule): per
    measurement, True where the rule has collapsed the boundary layer (sat = 1).
    """
    import numpy as np

    x_prior = np.asarray(x_prior, float)
    P_prior = np.asarray(P_prior, float)
    z = np.asarray(z, float)
    R = np.asarray(R, float)
    n = x_prior.size
    C = np.eye(n) if C is None else np.asarray(C, float)
    e = z - C @ x_prior                                  # eq 51
    CPC = C @ P_prior @ C.T
    S = CPC + R                                          # eq 55
    if not adaptive:
        K = P_prior @ C.T @ np.linalg.inv(S)             # Kalman gain
    else:
        M = S @ np.linalg.inv(CPC)                       # S (S - R)^-1
        ae = np.abs(e)
        with np.errstate(divide="ignore", invalid="ignore"):
            rho = np.diag(M) * ae                                 # eq 56: rho_opt
            if rho_fixed is not None:
                rho = np.minimum(rho, np.asarray(rho_fixed, float))  # SVSF-VBL
            ratio = np.where(ae > 0, ae / rho, 1.0 / np.diag(M))  # eq 57; |z~| = 0: the limit
        sat = np.clip(ratio, 0.0, 1.0)                   # eq 52
        if switched is not None:
            sat = np.where(np.asarray(switched, bool), 1.0, sat)
        K = np.linalg.pinv(C) @ np.diag(sat)             # eq 57 / 52: C+ diag(...)
    x_post = x_prior + K @ e                             # eq 53
    IKC = np.eye(n) - K @ C
    P_post = IKC @ P_prior @ IKC.T + K @ R @ K.T         # eq 54: Joseph form
    return x_post, P_post, K, e, S


def full_predict(x_post, P_post, acc, dt, Q):
    """General form of eq 48-50 (numpy): A = I12, B = dt I12, u of eq 48."""
    import numpy as np

    x_post = np.asarray(x_post, float)
    u = np.empty(N)
    u[list(POS_IDX)] = x_post[list(RATE_IDX)]            # eq 48: estimated rates
    u[list(RATE_IDX)] = np.asarray(acc, float)           # eq 48: commanded accelerations
    A = np.eye(N)
    B = dt * np.eye(N)
    x_prior = A @ x_post + B @ u                         # eq 49
    P_prior = A @ np.asarray(P_post, float) @ A.T + np.asarray(Q, float)  # eq 50
    return x_prior, P_prior
