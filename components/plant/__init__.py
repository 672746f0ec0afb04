"""Quadrotor plant component."""
