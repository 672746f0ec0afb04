"""The floor of the benchmark: the model cores of a scenario called directly, no FMI.

``FloorLoop(sc)`` builds the same core objects the FMUs build (by running each FMU shell's own
``setup()`` on the scenario's parameters, in plain Python, without loading any FMU), then
``run(stop_time)`` steps them in one plain Python loop that reproduces the master's
Gauss-Seidel data flow (docs/master.md) exactly:

    at t_k:  sources (trajectory r, disturbance d, noise w, v) at the sources' current time,
             sensor z = measure(x_k, v_k), filter posterior from z, controller u_k from
             (r, x_hat);
    then:    plant integrates [t_k, t_k+1] with u_k, d, w held; sensor commits z; filter
             commits the posterior and predicts with u_k's commanded accelerations;
             controller advances its shunting states; noise (and turbulence) advance;
             every source's time becomes t_k + h (float sum, as the FMU base does).

Each core computation is done once per step (the posterior and z are pure functions of the
same inputs, so the values equal what the FMU shells compute); the FMU shells recompute some
of them inside doStep, which the benchmark reports separately as a hot spot.

Only the topology of ``system/quadrotor.ssd`` is supported (trajectory, disturbance, plant,
sensor, filter, controller; identity connections); anything else raises ``Unsupported``.
"""
from __future__ import annotations

import importlib.util
import time
from fractions import Fraction
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

STATES = ("x", "vx", "y", "vy", "z", "vz", "phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot")
REFS = ("x_d", "vx_d", "ax_d", "y_d", "vy_d", "ay_d", "z_d", "vz_d", "az_d",
        "psi_d", "psi_dot_d", "psi_ddot_d")
DIST = ("d_x", "d_y", "d_z", "d_phi", "d_theta", "d_psi")
ROLES = ("trajectory", "disturbance", "plant", "sensor", "filter", "controller")


class Unsupported(RuntimeError):
    pass


def _load_class(model: str):
    """The FMU class of a project model, imported as plain Python (no FMU)."""
    from quadrotor_cosim.system.build.declarations import discover
    src = discover().get(model)
    if src is None or src.native:
        raise Unsupported(f"{model} is not a Python project FMU")
    module = importlib.import_module(f"quadrotor_cosim.components.{src.folder.name}.{src.module}")
    return getattr(module, src.cls)


def _shell(cfg, desc, t0: float):
    """An FMU shell object (plain Python, no FMI) with the scenario's parameters applied, as the
    master sets them (checked; an Enumeration as its item's integer)."""
    from quadrotor_cosim.system.engine.checks import check_parameters
    cls = _load_class(desc.md.modelName)
    obj = cls(instance_name=cfg.name, resources=None)
    obj.setup_experiment(t0)
    obj.enter_initialization_mode()
    for p in check_parameters(desc, cfg):
        vr = [obj.vr[p.name]]
        if p.kind == "Real":
            obj.set_real(vr, [p.value])
        elif p.kind == "Integer":
            obj.set_integer(vr, [p.value])
        elif p.kind == "Boolean":
            obj.set_boolean(vr, [p.value])
        else:
            obj.set_string(vr, [p.value])
    obj.exit_initialization_mode()
    err = getattr(obj, "_error", None)
    if err:
        raise RuntimeError(f"floor: {err}")
    return obj


class FloorLoop:
    def __init__(self, sc):
        from quadrotor_cosim.system.project import resolve
        system = resolve(sc)
        configs, links = system.components, system.links
        for comp, mapping in system.mappings.items():
            if mapping:
                raise Unsupported(f"component {comp}: variable mappings are not supported by the floor")
        self.descriptions = system.descriptions
        names = {c.name for c in configs}
        if names != set(ROLES):
            raise Unsupported(f"floor: needs components {ROLES}, scenario has {sorted(names)}")
        for ln in links:
            if ln.factor != 1.0 or ln.offset != 0.0:
                raise Unsupported(f"floor: linear transformation on {ln.label}")
        if sc.algorithm != "gauss-seidel" and sc.algorithm is not None:
            pass  # the floor is always the Gauss-Seidel data flow
        self.sc = sc
        self.configs = {c.name: c for c in configs}
        self.step = float(sc.step)
        self._step_frac = Fraction(repr(self.step)).limit_denominator(10**9)
        self.start = 0.0

    def build(self):
        sh = {n: _shell(self.configs[n], self.descriptions[n], self.start) for n in ROLES}
        self.shells = sh
        return sh

    def run(self, stop_time: float, record_last: bool = True, timed_parts: bool = False,
            as_shells: bool = False):
        """Run the loop to stop_time; returns (seconds of the stepping loop, steps, last values).

        timed_parts: also accumulate the time of each core call (slower; for the hot-spot table).
        as_shells: redo in the advance what the FMU shells redo in doStep (the sensor measures
        again, the filter recomputes the posterior before predicting); same values.
        """
        c = _Cores(self.build())
        span = Fraction(repr(float(stop_time))) - Fraction(repr(self.start))
        n = span / self._step_frac
        if n.denominator != 1:
            raise ValueError(f"stop time {stop_time} is not a whole number of steps")
        n = int(n)
        parts = dict.fromkeys(PARTS, 0.0) if timed_parts else None
        t_begin = time.perf_counter()
        end = self._timed_loop(c, n, parts) if timed_parts else self._loop(c, n, as_shells)
        elapsed = time.perf_counter() - t_begin
        last = _last_values(*end) if record_last else None
        if timed_parts:
            return elapsed, n, last, parts
        return elapsed, n, last

    def _time_base(self):
        """t_k = (s0n * den + k * num * s0d) / (s0d * den) = float(t0 + k*h) exactly."""
        s0 = Fraction(repr(self.start))
        return s0.numerator, s0.denominator, self._step_frac.numerator, self._step_frac.denominator

    def _loop(self, c, n: int, as_shells: bool):
        """The loop as the master's data flow runs it; the values of its last point."""
        s0n, s0d, num, den = self._time_base()
        h, at, d_at, turb, noise = self.step, c.at, c.d_at, c.turb, c.noise
        measure, commit, sensor_faults = c.measure, c.commit, c.sensor_faults
        update, predict, compute, advance = c.update, c.predict, c.compute, c.advance
        pstep, nadvance = c.pstep, noise.advance
        x = c.x0
        ts = self.start          # the sources' and sensor's current time (FMU base: t + h)
        for k in range(n + 1):
            t = (s0n * den + k * num * s0d) / (s0d * den)   # = float(t0 + k*h) exactly
            r = at(ts)
            d = d_at(ts) if turb is None else d_at(ts, turb.velocity())
            w, v = noise.w, noise.v
            z = measure(ts, x, v)
            post = update(z)
            u = compute(r, post.x)
            if k == n:
                break
            x_prev = x
            x = pstep(h, u[0], u[1], u[2], u[3], d, w)
            if as_shells:
                commit(measure(t, x_prev, v))
                predict(update(z), u[4:10], h)
            else:
                commit(measure(t, x_prev, v) if sensor_faults else z)
                predict(post, u[4:10], h)
            advance(h)
            nadvance()
            if turb is not None:
                turb.advance(h)
            ts = t + h
        return t, x, r, d, w, v, z, post, u

    def _timed_loop(self, c, n: int, parts: dict):
        """The same loop with every core call timed into ``parts``."""
        s0n, s0d, num, den = self._time_base()
        h, at, d_at, turb, noise = self.step, c.at, c.d_at, c.turb, c.noise
        measure, commit, sensor_faults = c.measure, c.commit, c.sensor_faults
        update, predict, compute, advance = c.update, c.predict, c.compute, c.advance
        pstep, nadvance = c.pstep, noise.advance
        x = c.x0
        ts = self.start
        pc = time.perf_counter
        for k in range(n + 1):
            t = (s0n * den + k * num * s0d) / (s0d * den)
            c0 = pc()
            r = at(ts)
            c1 = pc()
            d = d_at(ts) if turb is None else d_at(ts, turb.velocity())
            w, v = noise.w, noise.v
            c2 = pc()
            z = measure(ts, x, v)
            c3 = pc()
            post = update(z)
            c4 = pc()
            u = compute(r, post.x)
            c5 = pc()
            parts["trajectory"] += c1 - c0
            parts["disturbance"] += c2 - c1
            parts["sensor"] += c3 - c2
            parts["filter"] += c4 - c3
            parts["controller"] += c5 - c4
            if k == n:
                break
            x_prev = x
            x = pstep(h, u[0], u[1], u[2], u[3], d, w)
            c6 = pc()
            commit(measure(t, x_prev, v) if sensor_faults else z)
            predict(post, u[4:10], h)
            advance(h)
            nadvance()
            if turb is not None:
                turb.advance(h)
            c7 = pc()
            parts["plant"] += c6 - c5
            parts["advance"] += c7 - c6
            ts = t + h
        return t, x, r, d, w, v, z, post, u


PARTS = ("trajectory", "disturbance", "sensor", "filter", "controller", "plant", "advance")


class _Cores:
    """The model cores' functions the loop calls, taken from the shells once."""

    def __init__(self, sh: dict):
        traj = sh["trajectory"].model
        prof, self.noise, self.turb = sh["disturbance"].model
        sens = sh["sensor"].model
        filt = sh["filter"].model
        ctrl = sh["controller"].model
        plant = sh["plant"].model
        self.at, self.d_at = traj.at, prof.at
        self.measure, self.commit = sens.measure, sens.commit
        self.sensor_faults = bool(sens.ops)
        self.update, self.predict = filt.update, filt.predict
        self.compute, self.advance = ctrl.compute, ctrl.advance
        self.pstep, self.x0 = plant.step, plant.state()


def _last_values(t, x, r, d, w, v, z, post, u) -> dict:
    """The last point's values under the master's column names."""
    from quadrotor_cosim.components.controller.model import OUTPUT_NAMES
    last = {"time": t}
    last.update({f"plant.{s}": a for s, a in zip(STATES, x)})
    last.update({f"trajectory.{s}": a for s, a in zip(REFS, r)})
    last.update({f"disturbance.{s}": a for s, a in zip(DIST, d)})
    last.update({f"disturbance.w_{s}": a for s, a in zip(STATES, w)})
    last.update({f"disturbance.v_{s}": a for s, a in zip(STATES, v)})
    last.update({f"sensor.{s}_meas": a for s, a in zip(STATES, z)})
    last.update({f"filter.{s}": a for s, a in zip(STATES, post.x)})
    last.update({f"controller.{s}": a for s, a in zip(OUTPUT_NAMES, u)})
    return last
