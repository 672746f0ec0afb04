"""Reference trajectory component (paper Sec 4 helix and test profiles)."""
