"""RotorPy's multirotors as plant FMUs behind the plant contract (docs/vendor_plant.md)."""
