"""The Euler-angle kinematics of eq 3-4 (ZYX angles, body rates), shared by every plant of this
project: our plant integrates with them, the RotorPy plant converts RotorPy's body rates with them.
In ``common`` so each plant FMU packs only its own folder and ``common``."""
import math


def euler_rates(phi, th, pr, qr, rr):
    """Eq 3-4: body rates -> Euler-angle rates (inverse of omega = W(xi) xi_dot)."""
    cph, sph = math.cos(phi), math.sin(phi)
    cth, tth = math.cos(th), math.tan(th)
    dphi = pr + (sph * qr + cph * rr) * tth
    dth = cph * qr - sph * rr
    dpsi = (sph * qr + cph * rr) / cth
    return dphi, dth, dpsi


def body_rates(phi, th, dphi, dth, dpsi):
    """Eq 4 (row 1 with S_theta): omega = W(xi) xi_dot."""
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(th), math.sin(th)
    return (dphi - sth * dpsi,
            cph * dth + sph * cth * dpsi,
            -sph * dth + cph * cth * dpsi)
