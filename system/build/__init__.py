"""The build: declarations -> sources -> FMUs, in one direction.

Modules, in the order the data flows:

* declarations.py: each component folder's ``component.toml`` (which FMUs, which class, which C
  files), the files an FMU is made from, a staged import of its class;
* description.py: the one modelDescription writer (FMI 2.0 and 3.0, Python and native FMUs);
  c_interface.py: the C side of the same declaration (variables.h/.c); documentation.py;
* python_fmu.py: a Python FMU (our FMI layer, layer.py, over pythonfmu's runtime);
  native_fmu.py: a native FMU (the C glue of components/native and the component's C core);
  toolchain.py: compilers, FMI headers, platforms;
* library.py: build/fmus (or the per-user cache), staleness, ``ensure_built``;
  ``python -m quadrotor_cosim.system.build`` (__main__.py) is its command line.

Nothing under components/ imports this package or anything else of system/.
"""
