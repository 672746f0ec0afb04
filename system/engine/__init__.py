"""A fixed-step co-simulation engine for FMI 2.0 and FMI 3.0 co-simulation FMUs over SSP 1.0
systems; it knows FMI and SSP, not the systems it runs (docs/master.md).

Modules by concern, one line each (docs/master.md has the same table; tests/test_docs.py fails
when either misses a module of this folder or names one that is gone):

Entry points and failures
  errors         the two failure kinds: ConfigurationError (bad input) and SimulationError
  cli            what every entry point does around its main: exit codes, no traceback
  signals        the one signal policy: SIGINT, SIGTERM, SIGHUP stop at the next step boundary
FMU archives and descriptions
  archives       archive checks, safe extraction once per process and FMU version, cleanup
  cache          verified caches: source and file hashes checked before use, a lock, atomic renames
  packing        FMU archives written byte for byte the same (SOURCE_DATE_EPOCH)
  paths          per-user folders (the cache) when the package is not a source checkout; a path's text checked
  compat         every workaround of fmpy and pythonfmu
  description    a modelDescription read and checked once (FMI 2.0 and 3.0)
  units          SI exponents, factor and offset of a unit; a connection's transformation
  checks         links, causality, types, units, parameters, before anything runs
  setters        values into an FMU through the setter of their declared type (FMI 2.0 and 3.0)
Systems and scenarios
  configuration  what the master is given: components, links, recorded variables, bounds
  ssp            SSD files: reading (schema-validated), writing, .ssp packing
  scenario       TOML scenarios (extends, overrides), resolved once onto FMU names and units
  validation     checks of a scenario's tables (bounds, components, mappings)
  inputs         what the runner is handed: a scenario, an .ssp, a single .fmu, --set
  inputfile      input signals from a CSV file (--input-file), applied as FMPy applies them
  references     files named in a scenario, sweep or spec: relative paths, shipped files by name
  graph          feedthrough edges, algebraic loops, the order
  timebase       communication points counted in integers
Stepping
  master         the lifecycle: check, instantiate, initialise, step, reset, free
  algorithms     Gauss-Seidel and Jacobi, and the Python reference stepping loop
  cloop          the same stepping loop in C (cstep/cloop.c), where it can run
  cstep/         the C stepping core (cstep.c), its CPython binding (cloop.c), the C master
  cplan          plans for the standalone C master (cstep/fmi2_master.c); running it
  cbuild         the engine's C sources compiled on first use, content-addressed
  recording      the value table's layout, the recorded columns, bounds, divergence
  pacing         real-time pacing against the wall clock
  isolation      an FMU in its own worker process, with a per-call watchdog
  session        a system held open: reset, advance, results in memory (the Python API's)
Results
  execution      one scenario run into an output folder
  staging        transactional output folders: staging folder, lock, one publish
  ownership      what in an output folder is ours: the refusals before a run, file-by-file commits
  results        the CSV stream and atomic JSON files
  csvtext        the CSV text of rows of doubles (orjson's digits, the C layout pass, repr)
  csvmend/       the C layout pass of the CSV text (csvmend.c)
  formats        the units sidecar, MAT v5, HDF5
  manifest       manifest.json: what a run was made of
  postprocess    applications and their streaming observers (the metrics)
Many runs and other tools
  ensemble       many runs (RunSpec, Pool) in this process or on Dask: sweeps, report, tuning
  cluster        Dask clusters: a scheduler's address checked and reached, workers that ignore SIGINT
  sweep_file     sweep files expanded into runs with stable ids
  sweep          a sweep on the ensemble driver: the table, the summary, resume
  containers     a subsystem as one fmpy container FMU
  interop        export as a self-contained .ssp; runs in libcosim and ECOS, compared
"""
from .compat import exit_process, reset_fmpy_logger
from .configuration import Bound, ComponentConfig, Link, Probe, VarMap
from .errors import ConfigurationError, SimulationError
from .master import ALGORITHMS, Master

__all__ = ["ALGORITHMS", "Bound", "ComponentConfig", "ConfigurationError", "Link", "Master", "Probe",
           "SimulationError", "VarMap", "exit_process", "reset_fmpy_logger"]
