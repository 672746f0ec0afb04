"""Shared FMI plumbing for every FMU the project builds."""
