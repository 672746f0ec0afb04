"""FMI/SSP master, build and run tools (knows FMI and SSP, not quadrotors)."""
