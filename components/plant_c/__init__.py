"""QuadrotorC: the plant interface implemented in C (FMI 2.0), the vendor-plant template.

See docs/vendor_plant.md. Build with ``python -m components.plant_c.build_c OUT.fmu``.
"""
