"""Bioinspired / conventional backstepping sliding mode controller (paper eq 16-48)."""
