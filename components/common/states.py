"""The 12 states of the plant interface: one table for every component that names them.

State order (the paper's P, eq 51): x, vx, y, vy, z, vz, phi, phi_dot, theta, theta_dot,
psi, psi_dot.
"""

STATE_NAMES = ("x", "vx", "y", "vy", "z", "vz", "phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot")
STATE_UNITS = ("m", "m/s", "m", "m/s", "m", "m/s", "rad", "rad/s", "rad", "rad/s", "rad", "rad/s")

# name -> (description, the paper's symbol)
STATE_DESC = {
    "x": ("inertial x position", "eta_x"), "vx": ("inertial x velocity", "eta_x_dot"),
    "y": ("inertial y position", "eta_y"), "vy": ("inertial y velocity", "eta_y_dot"),
    "z": ("inertial z position (up)", "eta_z"), "vz": ("inertial z velocity", "eta_z_dot"),
    "phi": ("roll angle", "xi_phi"), "phi_dot": ("roll angle rate", "xi_phi_dot"),
    "theta": ("pitch angle", "xi_theta"), "theta_dot": ("pitch angle rate", "xi_theta_dot"),
    "psi": ("yaw angle", "xi_psi"), "psi_dot": ("yaw angle rate", "xi_psi_dot"),
}
