"""The vessel's on-board autopilot: surge-speed and yaw-rate loops for the dynamic model.

The guidance law (23) outputs references ``(u_r, r_r)``; on the kinematic
model (2) the plant takes them as velocities. On the 3-DOF manoeuvring model
(:mod:`usvfleet.plant.otter`) the vessel turns them into a surge force and a
yaw moment itself, from its own on-board data only (measured surge ``u`` and
yaw rate ``r``), and sends those to the plant. Per axis, a PI loop with a
model-based feed-forward of the nominal damping::

    tau_X = m_u (k_u e_u + ki_u I_u) + d_u u_r,                 e_u = u_r - u
    tau_N = m_r (k_r e_r + ki_r I_r) + (d_r + d_rr |r_r|) r_r,  e_r = r_r - r

``m_u = m - X_udot``, ``m_r = I_z - N_rdot`` and the damping coefficients are
the vessel's nominal model (for the Otter, :data:`usvfleet.plant.otter.OTTER`),
i.e. what the designer of the autopilot knows; current, wind and sway coupling
are not known to it. The thrusters' published limits are: the output is
limited to what two propellers at ``y = -+arm`` can produce, **yaw first**
(``|tau_N| <= arm (T_max - T_min)``, then ``tau_X`` within
``[2 T_min + |tau_N|/arm, 2 T_max - |tau_N|/arm]``, so that neither thrust
saturates). Without that, an infeasible yaw demand saturates both propellers in
opposite directions and the surge force becomes ``T_max + T_min`` whatever the
surge loop asks (measured: the vessel kept 0.6 m/s while asking for 0). The
integrators are clamped so that their term alone never exceeds the nominal
force/moment limit (anti-windup), and an integral is frozen while its output is
limited.
Integration is forward Euler at the control step (the loops are slow
against it: k dt << 1).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AutopilotParams:
    """Gains and the nominal model of one vessel's autopilot (SI units).

    Parameters
    ----------
    mass_surge_kg, inertia_yaw_kgm2 : float
        ``m - X_udot`` (kg) and ``I_z - N_rdot`` (kg m^2) of the nominal model.
    damping_surge_ns_per_m : float
        Linear surge damping ``-X_u`` (N s/m).
    damping_yaw_nms : float
        Linear yaw damping ``-N_r`` (N m s).
    damping_yaw_quadratic_nms2 : float
        Quadratic yaw damping ``-N_|r|r`` (N m s^2).
    k_surge_per_s, ki_surge_per_s2 : float
        Proportional (1/s) and integral (1/s^2) gains of the surge-speed loop.
    k_yaw_per_s, ki_yaw_per_s2 : float
        Proportional (1/s) and integral (1/s^2) gains of the yaw-rate loop.
    surge_force_max_n, yaw_moment_max_nm : float
        Nominal limits (N, N m) for anti-windup.
    dt_s : float
        Control step (s).
    thrust_max_n, thrust_min_n, propeller_arm_m : float or None
        Per-propeller forward and reverse (negative) thrust limits (N) and the propellers' lever arm (m):
        the output is limited to the feasible set (module docstring); None: not limited.
    """

    mass_surge_kg: float
    inertia_yaw_kgm2: float
    damping_surge_ns_per_m: float
    damping_yaw_nms: float
    damping_yaw_quadratic_nms2: float
    k_surge_per_s: float
    ki_surge_per_s2: float
    k_yaw_per_s: float
    ki_yaw_per_s2: float
    surge_force_max_n: float
    yaw_moment_max_nm: float
    dt_s: float
    thrust_max_n: float | None = None
    thrust_min_n: float | None = None
    propeller_arm_m: float | None = None


class SpeedYawAutopilot:
    """PI surge-speed and yaw-rate loops with damping feed-forward (see module docstring)."""

    __slots__ = ("p", "i_u", "i_r")

    def __init__(self, params: AutopilotParams) -> None:
        self.p = params
        self.i_u = 0.0  # integral of the surge-speed error (m)
        self.i_r = 0.0  # integral of the yaw-rate error (rad)

    def step(self, u_ref_mps: float, r_ref_radps: float, u_mps: float, r_radps: float) -> tuple[float, float]:
        """Surge force (N) and yaw moment (N m) for references and measurements at this step."""
        p = self.p
        e_u = u_ref_mps - u_mps
        e_r = r_ref_radps - r_radps
        ff_u = p.damping_surge_ns_per_m * u_ref_mps
        ff_r = (p.damping_yaw_nms + p.damping_yaw_quadratic_nms2 * abs(r_ref_radps)) * r_ref_radps
        tau_x = p.mass_surge_kg * (p.k_surge_per_s * e_u + p.ki_surge_per_s2 * self.i_u) + ff_u
        tau_n = p.inertia_yaw_kgm2 * (p.k_yaw_per_s * e_r + p.ki_yaw_per_s2 * self.i_r) + ff_r
        if p.propeller_arm_m is None:
            sat_x, sat_n = abs(tau_x) >= p.surge_force_max_n, abs(tau_n) >= p.yaw_moment_max_nm
            out_x, out_n = tau_x, tau_n
        else:  # the feasible set of the two propellers, yaw first (module docstring)
            arm, hi, lo = p.propeller_arm_m, p.thrust_max_n, p.thrust_min_n
            out_n = _clamp(tau_n, arm * (hi - lo))
            spare = abs(out_n) / arm
            out_x = min(max(tau_x, 2.0 * lo + spare), 2.0 * hi - spare)
            sat_x, sat_n = out_x != tau_x, out_n != tau_n
        # conditional integration: freeze an integrator while its output is limited in its error's direction
        if not sat_x or (tau_x > 0) != (e_u > 0):
            self.i_u = _clamp(self.i_u + e_u * p.dt_s, p.surge_force_max_n / (p.mass_surge_kg * p.ki_surge_per_s2))
        if not sat_n or (tau_n > 0) != (e_r > 0):
            self.i_r = _clamp(self.i_r + e_r * p.dt_s, p.yaw_moment_max_nm / (p.inertia_yaw_kgm2 * p.ki_yaw_per_s2))
        return out_x, out_n


def _clamp(value: float, limit: float) -> float:
    return -limit if value < -limit else (limit if value > limit else value)
