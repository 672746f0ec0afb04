"""quadrotor-cosim: FMI co-simulation of the paper "Bioinspired backstepping sliding mode control
and adaptive sliding innovation filter of quadrotor unmanned aerial vehicles".

The Python API (system/api.py, docs/api.md), one import line in a checkout and installed alike::

    import quadrotor_cosim as qc
    res = qc.simulate("default", stop_time=20)
    with qc.Simulation("hover") as sim: ...
    ens = qc.run_many("default", seeds=range(1, 21), workers=2)

The names load on first use, so importing a submodule (``quadrotor_cosim.system.engine``, an FMU
build) does not import the API's dependencies.
"""

API = ("ConfigurationError", "Ensemble", "Results", "SimulationError", "Simulation", "grid", "load",
       "native_available", "run_many", "scenarios", "simulate")
__all__ = list(API)


def __getattr__(name: str):
    if name in API:
        from .system import api
        return getattr(api, name)
    raise AttributeError(f"module 'quadrotor_cosim' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(API))
