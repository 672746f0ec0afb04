"""A native-only test component (its adapter and declaration)."""
