"""Disturbance and noise sources: the paper's d (eq 13, Sec 4.2) and the noises w, v (Sec 4.1).

Plain Python, no FMI. Two independent parts:

* :class:`DisturbanceProfile`: the six disturbance accelerations
  ``d_x, d_y, d_z`` [m/s2] and ``d_phi, d_theta, d_psi`` [rad/s2] added in eq 13,
  as a pure function of time (profiles ``none``, ``paper``, ``constant``,
  ``step``, ``gust``).
* :class:`DrydenTurbulence`: MIL-F-8785C Dryden turbulence velocities, exact
  discretisation of the shaping filters, driven by its own seeded stream; the
  ``dryden`` profile turns them into accelerations like the gust.
* :class:`NoiseSource`: process noise ``w_k`` (variance Q per communication
  step) and measurement noise ``v_k`` (variance R), one sample per
  communication step k, from independent PCG64 streams derived from one seed.

See docs/disturbance_sensor.md for the formulas, the standards cited and every
choice made where the paper is silent.
"""
from __future__ import annotations

import math

import numpy as np

from ..common.interface import SEC41_VARIANCES, TABLE1

# Sec 4.1: Q = R, the list mapped literally onto the state order (components/common/interface.py)
PAPER_VARIANCES = SEC41_VARIANCES

PROFILES = ("none", "paper", "constant", "step", "gust", "dryden")
GUST_SHAPES = ("ramp", "pulse")

# eq 8 drag per unit mass with Table 1: c_di / m
DRAG_RATIO_DEFAULT = tuple(TABLE1[c] / TABLE1["m"] for c in ("c_dx", "c_dy", "c_dz"))

# tolerance of the onset comparison: master times are sums of step sizes
ONSET_EPS = 1e-9

_ZERO6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class DisturbanceProfile:
    """Six disturbance accelerations as a function of time.

    ``d(t) = scale * base(t)`` for ``t >= onset`` and 0 before (each entry is a
    single float multiplication, so scale 4 gives exactly four times the
    scale-1 values).

    base(t) per profile:
      none:     0
      paper:    Sec 4.2: d_x = d_y = 0.1 sin t, d_z = 0.1 cos t,
                d_phi = d_theta = 0.4, d_psi = 0.4 sin t (absolute time t)
      constant: ``values`` (six numbers), for every t >= onset
      step:     ``values`` from onset on (same signal as constant; the name
                says the switch-on time matters)
      dryden:   (c_di/m) * turbulence velocity i (``DrydenTurbulence``, passed in
                as ``wind``), translational axes only
      gust:     MIL-F-8785C 3.7.4 1-cosine gust in each translational axis,
                converted to acceleration by the eq 8 drag: d_i = (c_di/m) u_i(t)
                with u_i(t) = (V_i/2)(1 - cos(pi tau / t_m)) for 0 <= tau <= t_m,
                tau = t - onset, then V_i ("ramp", the standard's form) or
                back to zero over [t_m, 2 t_m] ("pulse", full 1-cosine wave);
                rotational entries 0.
    """

    def __init__(self, profile="none", scale=1.0, onset=0.0, values=_ZERO6,
                 gust_amplitude=(0.0, 0.0, 0.0), gust_rise_time=1.0,
                 gust_shape="ramp", drag_ratio=DRAG_RATIO_DEFAULT):
        if profile not in PROFILES:
            raise ValueError(f"profile {profile!r} is not one of {', '.join(PROFILES)}")
        if gust_shape not in GUST_SHAPES:
            raise ValueError(f"gust_shape {gust_shape!r} is not one of {', '.join(GUST_SHAPES)}")
        if profile == "gust" and not gust_rise_time > 0.0:
            raise ValueError("gust_rise_time must be > 0")
        self.profile = profile
        self.scale = float(scale)
        self.onset = float(onset)
        self.values = tuple(float(x) for x in values)
        if len(self.values) != 6:
            raise ValueError("values must have six entries")
        self.gust_amplitude = tuple(float(x) for x in gust_amplitude)
        self.gust_rise_time = float(gust_rise_time)
        self.gust_shape = gust_shape
        self.drag_ratio = tuple(float(x) for x in drag_ratio)
        s = self.scale
        self._scaled_values = tuple(s * x for x in self.values)

    def base(self, t: float, wind=(0.0, 0.0, 0.0)):
        """Unscaled disturbance at time t (no onset gating); ``wind``: Dryden velocities."""
        pr = self.profile
        if pr == "none":
            return _ZERO6
        if pr == "dryden":
            k = self.drag_ratio
            return (k[0] * wind[0], k[1] * wind[1], k[2] * wind[2], 0.0, 0.0, 0.0)
        if pr == "paper":  # Sec 4.2
            st, ct = math.sin(t), math.cos(t)
            return (0.1 * st, 0.1 * st, 0.1 * ct, 0.4, 0.4, 0.4 * st)
        if pr in ("constant", "step"):
            return self.values
        # gust
        g = self.gust_shape_factor(t - self.onset)
        k, a = self.drag_ratio, self.gust_amplitude
        return ((k[0] * a[0]) * g, (k[1] * a[1]) * g, (k[2] * a[2]) * g, 0.0, 0.0, 0.0)

    def gust_shape_factor(self, tau: float) -> float:
        """u(tau)/V_m of the MIL-F-8785C 1-cosine gust, tau = time since onset."""
        tm = self.gust_rise_time
        if tau < 0.0:
            return 0.0
        if tau <= tm:
            return 0.5 * (1.0 - math.cos(math.pi * tau / tm))
        if self.gust_shape == "ramp":
            return 1.0
        if tau <= 2.0 * tm:
            return 0.5 * (1.0 - math.cos(math.pi * tau / tm))
        return 0.0

    def at(self, t: float, wind=(0.0, 0.0, 0.0)):
        """Disturbance d(t) = scale * base(t) for t >= onset, else zeros."""
        if t < self.onset - ONSET_EPS:
            return _ZERO6
        pr = self.profile
        s = self.scale
        if pr == "none":
            return _ZERO6
        if pr == "dryden":
            k = self.drag_ratio
            return (s * (k[0] * wind[0]), s * (k[1] * wind[1]), s * (k[2] * wind[2]),
                    0.0, 0.0, 0.0)
        if pr == "paper":  # Sec 4.2, times scale (Table 4: scale 4)
            st, ct = math.sin(t), math.cos(t)
            return (s * (0.1 * st), s * (0.1 * st), s * (0.1 * ct),
                    s * 0.4, s * 0.4, s * (0.4 * st))
        if pr in ("constant", "step"):
            return self._scaled_values
        g = self.gust_shape_factor(t - self.onset)
        k, a = self.drag_ratio, self.gust_amplitude
        return (s * ((k[0] * a[0]) * g), s * ((k[1] * a[1]) * g), s * ((k[2] * a[2]) * g),
                0.0, 0.0, 0.0)


FT = 0.3048  # m per ft


def mil_low_altitude(altitude_m: float, w20: float):
    """MIL-F-8785C 3.7.3.2 / MIL-HDBK-1797 low-altitude Dryden parameters (h < 1000 ft).

    ``altitude_m`` above ground [m], ``w20`` wind speed at 20 ft [m/s]. Returns
    ((sigma_u, sigma_v, sigma_w) [m/s], (L_u, L_v, L_w) [m]):
    L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (h in ft),
    sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4.
    """
    h = altitude_m / FT
    if not 0.0 < h < 1000.0:
        raise ValueError("low-altitude model needs 0 < altitude < 1000 ft (304.8 m)")
    c = 0.177 + 0.000823 * h
    lw = h * FT
    lu = h / c ** 1.2 * FT
    sw = 0.1 * w20
    su = sw / c ** 0.4
    return (su, su, sw), (lu, lu, lw)


# defaults: 10 m above ground, "light" turbulence W20 = 15 kt (MIL-F-8785C Fig. 11)
DRYDEN_SIGMA_DEFAULT, DRYDEN_LENGTH_DEFAULT = mil_low_altitude(10.0, 15.0 * 1852.0 / 3600.0)


def dryden_autocorrelation(tau, sigma, length, airspeed, component):
    """Correlation function of the MIL-F-8785C Dryden forms at time lag tau [s].

    longitudinal (u):   sigma^2 exp(-V|tau|/L)
    lateral/vertical:   sigma^2 exp(-V|tau|/L) (1 - V|tau|/(2L))
    """
    a = np.abs(np.asarray(tau, dtype=float)) * airspeed / length
    r = sigma * sigma * np.exp(-a)
    return r if component == "u" else r * (1.0 - 0.5 * a)


def dryden_psd(omega, sigma, length, airspeed, component):
    """One-sided PSD Phi(omega) [(m/s)^2 / (rad/s)] of the Dryden forms (MIL-F-8785C 3.7.2.3).

    Phi(omega) = Phi(Omega) / V with Omega = omega / V and
    Phi_u(Omega) = sigma^2 (2L/pi) / (1 + (L Omega)^2),
    Phi_v,w(Omega) = sigma^2 (L/pi) (1 + 3 (L Omega)^2) / (1 + (L Omega)^2)^2;
    integral over omega in [0, inf) is sigma^2.
    """
    om = np.asarray(omega, dtype=float)
    T = length / airspeed
    y2 = (T * om) ** 2
    if component == "u":
        return sigma * sigma * (2.0 * T / math.pi) / (1.0 + y2)
    return sigma * sigma * (T / math.pi) * (1.0 + 3.0 * y2) / (1.0 + y2) ** 2


class DrydenTurbulence:
    """Dryden turbulence velocities (u, v, w) along (x, y, z), sampled every step.

    Shaping filters driven by unit white noise eta (two-sided, E eta(t) eta(s) = delta):
      u: H(s) = sigma sqrt(2T) / (1 + T s)
      v, w: H(s) = sigma sqrt(T) (1 + sqrt(3) T s) / (1 + T s)^2,  T = L / V,
    whose |H(j omega)|^2 = pi Phi(omega) (``dryden_psd``). Each filter is
    discretised exactly for the step h (x_{k+1} = Ad x_k + chol(Qd) n_k, Van
    Loan), and starts from its stationary distribution, so the samples have
    exactly the autocorrelation ``dryden_autocorrelation`` at lags k h.
    Five standard normals per step (1 + 2 + 2 states), from their own stream.
    """

    def __init__(self, gen, sigma=DRYDEN_SIGMA_DEFAULT, length=DRYDEN_LENGTH_DEFAULT,
                 airspeed=5.0, block=1024):
        if not airspeed > 0.0 or any(not L > 0.0 for L in length):
            raise ValueError("Dryden airspeed and scale lengths must be > 0")
        if any(not s >= 0.0 for s in sigma):
            raise ValueError("Dryden intensities must be >= 0")
        self.sigma = tuple(float(s) for s in sigma)
        self.length = tuple(float(L) for L in length)
        self.airspeed = float(airspeed)
        self._gen = gen
        self.block = int(block)
        self._buf = self._gen.standard_normal((self.block, 5)).tolist()
        self._pos = 0
        self._h = None
        self._disc = None
        # continuous models: (A, B, C) per axis
        self._models = []
        for i, (s, L) in enumerate(zip(self.sigma, self.length)):
            T = L / self.airspeed
            if i == 0:
                A = np.array([[-1.0 / T]])
                B = np.array([[s * math.sqrt(2.0 / T)]])
                C = np.array([[1.0]])
            else:
                A = np.array([[0.0, 1.0], [-1.0 / T ** 2, -2.0 / T]])
                B = np.array([[0.0], [1.0]])
                g = s * math.sqrt(T) / T ** 2
                C = np.array([[g, g * math.sqrt(3.0) * T]])
            self._models.append((A, B, C))
        self._C = [m[2][0].tolist() for m in self._models]
        # stationary start: x0 = chol(P_inf) n, P_inf from A P + P A' + B B' = 0
        from scipy.linalg import solve_continuous_lyapunov
        n = self._next_normals()
        self.x = []
        j = 0
        for A, B, C in self._models:
            P = solve_continuous_lyapunov(A, -B @ B.T)
            Lc = _chol(P)
            k = A.shape[0]
            self.x.append([float(v) for v in Lc @ np.array(n[j:j + k])])
            j += k

    def _next_normals(self):
        n = self._buf[self._pos]
        self._pos += 1
        if self._pos == self.block:
            self._buf = self._gen.standard_normal((self.block, 5)).tolist()
            self._pos = 0
        return n

    def _discretise(self, h):
        from scipy.linalg import expm
        disc = []
        for A, B, C in self._models:
            k = A.shape[0]
            M = np.zeros((2 * k, 2 * k))
            M[:k, :k] = -A
            M[:k, k:] = B @ B.T
            M[k:, k:] = A.T
            F = expm(M * h)
            Ad = F[k:, k:].T
            Qd = Ad @ F[:k, k:]
            Qd = 0.5 * (Qd + Qd.T)
            disc.append((Ad.tolist(), _chol(Qd).tolist()))
        self._h = h
        self._disc = disc

    def velocity(self):
        """Current turbulence velocities (u, v, w) [m/s]."""
        return tuple(sum(c * x for c, x in zip(Ci, xi)) for Ci, xi in zip(self._C, self.x))

    def advance(self, h):
        """Advance the filters by one step of size h."""
        if h != self._h:
            self._discretise(h)
        n = self._next_normals()
        j = 0
        new = []
        for (Ad, Lq), x in zip(self._disc, self.x):
            k = len(x)
            nk = n[j:j + k]
            j += k
            new.append([sum(Ad[r][c] * x[c] for c in range(k)) + sum(Lq[r][c] * nk[c] for c in range(k))
                        for r in range(k)])
        self.x = new


def _chol(P):
    """Lower Cholesky factor of a symmetric positive semi-definite matrix (zeros allowed)."""
    P = np.asarray(P, dtype=float)
    k = P.shape[0]
    L = np.zeros_like(P)
    for i in range(k):
        for j in range(i + 1):
            s = P[i, j] - L[i, :j] @ L[j, :j]
            if i == j:
                L[i, i] = math.sqrt(s) if s > 0.0 else 0.0
            else:
                L[i, j] = s / L[j, j] if L[j, j] > 0.0 else 0.0
    return L


def noise_generators(seed: int):
    """Independent PCG64 generators for (w, v, spare) from one integer seed.

    ``SeedSequence(seed).spawn(3)``: child i has spawn_key (i,), so each stream
    depends only on the seed and its index, never on the other streams' use.
    """
    children = np.random.SeedSequence(int(seed)).spawn(3)
    return tuple(np.random.Generator(np.random.PCG64(c)) for c in children)


class NoiseSource:
    """White Gaussian process noise w_k and measurement noise v_k.

    ``w_k = sqrt(Q) * n_k`` and ``v_k = sqrt(R) * m_k``, where n_k and m_k are
    12-vectors of standard normals: row k of the w stream and of the v stream.
    Row k is the same whatever the block size (numpy's Generator draws
    standard normals one after another from the bit stream, filling C order),
    so the value at step k is a function of (seed, k) only. Sample k is
    current after k calls of :meth:`advance`.
    """

    def __init__(self, seed=0, Q=PAPER_VARIANCES, R=PAPER_VARIANCES,
                 process=True, measurement=True, block=1024):
        Q = tuple(float(q) for q in Q)
        R = tuple(float(r) for r in R)
        if len(Q) != 12 or len(R) != 12:
            raise ValueError("Q and R need 12 entries")
        if any(not (q >= 0.0 and math.isfinite(q)) for q in Q + R):
            raise ValueError("variances must be finite and >= 0")
        if block < 1:
            raise ValueError("block must be >= 1")
        self.seed = int(seed)
        self.block = int(block)
        self.process = bool(process)
        self.measurement = bool(measurement)
        self.sq = tuple(math.sqrt(q) for q in Q)
        self.sr = tuple(math.sqrt(r) for r in R)
        self._gw, self._gv, _ = noise_generators(self.seed)
        self.k = 0
        self._pos = 0           # index of sample k inside the current block
        self._bw = self._draw(self._gw)
        self._bv = self._draw(self._gv)
        self._set_current()

    def _draw(self, gen):
        return gen.standard_normal((self.block, 12)).tolist()

    def _set_current(self):
        zero = (0.0,) * 12
        if self.process:
            n = self._bw[self._pos]
            s = self.sq
            self.w = tuple([s[i] * n[i] for i in range(12)])
        else:
            self.w = zero
        if self.measurement:
            n = self._bv[self._pos]
            s = self.sr
            self.v = tuple([s[i] * n[i] for i in range(12)])
        else:
            self.v = zero

    def advance(self):
        """Move to sample k+1 (draws the next block when the current one is used up)."""
        self.k += 1
        self._pos += 1
        if self._pos == self.block:
            self._bw = self._draw(self._gw)
            self._bv = self._draw(self._gv)
            self._pos = 0
        self._set_current()
