"""The quadrotor loop as blocks: the flight stack and the closed loop as fmpy container FMUs.

``FlightStack.fmu``: trajectory + filter + controller (inputs ``<state>_meas``, outputs the four
controls); ``ClosedLoop.fmu``: every component of the scenario (no inputs). How the container
exchanges values and how the connection order reproduces our algorithms: system/engine/containers.py
and docs/interoperability.md.
"""
from __future__ import annotations

from pathlib import Path

from quadrotor_cosim.system.engine.containers import build_closed_loop, build_container, split, unmapped

FLIGHT_STACK = ("trajectory", "filter", "controller")   # component names in quadrotor.ssd


def build_flight_stack(sc, out: Path, exchange: str | None = None) -> Path:
    configs, links = unmapped(sc, "FlightStack")
    inside, internal, ins, outs = split(configs, links, FLIGHT_STACK)
    return build_container("FlightStack", inside, internal, out, inputs=ins, outputs=outs, step=sc.step,
                           stop_time=sc.stop_time, exchange=exchange or sc.algorithm,
                           description="Flight-control stack (trajectory, ASIF filter, backstepping "
                                       "controller) of " + sc.name)


__all__ = ["FLIGHT_STACK", "build_closed_loop", "build_flight_stack"]
