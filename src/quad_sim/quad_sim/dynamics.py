"""Nonlinear rigid-body quadrotor ('+' geometry) with quaternion attitude, RK4 integrator.

Frames: world ENU ('map'), body FLU ('base_link'), rotor order of the contract:
1 front (+x), 2 right (-y), 3 rear (-x), 4 left (+y). Thrust F_i = b Omega_i^2 along body +z.
Torques (THESIS.md §2, U2..U4, from r_i x F_i):
    tau_x = l b (Omega4^2 - Omega2^2)      roll
    tau_y = l b (Omega3^2 - Omega1^2)      pitch (rear rotor at -x pushes the nose down, +y)
    tau_z = d (-Omega1^2 + Omega2^2 - Omega3^2 + Omega4^2)
The yaw signs mean rotors 1/3 spin counter-clockwise seen from above (+z spin vector, their
drag reaction turns the body clockwise) and 2/4 clockwise: `VehicleParams.spin` = +1, the
thesis. spin = -1 reverses every rotor (tau_z and Omega_r change sign): ArduCopter's '+' frame,
whose front and rear motors spin clockwise. The rotors' angular momentum is then
h = -J Omega_r e_z with Omega_r = -Omega1 + Omega2 - Omega3 + Omega4, and Euler's equation
    I dw/dt = tau - w x (I w) - w x h = tau - w x (I w) + J Omega_r (w x e_z)
which is the digest's full form "sum J (w x e_z) Omega_i (-1)^i". (The thesis's small-angle
equations carry the opposite sign on this term; that sign belongs to a z-down convention and is
not consistent with its own U4 in z-up axes.)

Motor lag: dOmega/dt = (Omega_cmd - Omega)/tau. With the command held over a step it is solved
exactly (exponential) and fed to the RK4 stages, so only the 13 rigid-body states are integrated.

Rigs:
- free: full 6-DOF flight; optional floor at `ground_z` (vehicle rests on it, no bounce).
- gimbal: the thesis's three-axis gimbal with the pivot at the CG: position fixed, rotation free,
  roll and pitch limited to +-limit by hard stops. The gimbal is modelled as yaw (outer) ->
  pitch -> roll (inner) rings, i.e. the ZYX Euler angles; a stop clamps its angle and removes the
  outward Euler rate (inelastic, `restitution` 0) or reverses it scaled by `restitution`.
- single_axis: position fixed, only roll or only pitch free (the others locked), +-limit stops.
On the rigs the accelerometer therefore reads the constraint force: R^T (0, 0, g) at the CG.
"""
import math

import numpy as np

from quad_common.rotations import (body_to_euler_rates, euler_rates_to_body, from_euler_rpy,
                                   to_euler_rpy, to_rotation)
from quad_sim.params import RPM_TO_RAD_S

RIGS = ('free', 'gimbal', 'single_axis')


def _floats(v):
    """Python floats (the integrator's scalar arithmetic is faster on them than on numpy's)."""
    return [float(x) for x in v]


class Quadrotor:
    """State and integrator. State s = [p(3) v(3) q(4: w x y z) w(3)] plus rotor speeds [rpm].

    q (Hamilton, w-first, quad_common.rotations) rotates body (FLU) vectors into map (ENU).
    """

    def __init__(self, veh, mot, rig='free', rig_limit_deg=20.0, single_axis='pitch',
                 ground_z=None, restitution=0.0):
        if rig not in RIGS:
            raise ValueError(f'rig must be one of {RIGS}, got {rig!r}')
        if single_axis not in ('roll', 'pitch'):
            raise ValueError(f"single_axis must be 'roll' or 'pitch', got {single_axis!r}")
        self.veh = veh
        self.mot = mot
        self.rig = rig
        self.limit = math.radians(rig_limit_deg)
        self.single_axis = single_axis
        self.ground_z = ground_z
        self.restitution = float(restitution)
        self.s = [0.0] * 13
        self.s[6] = 1.0
        self.rpm = [0.0, 0.0, 0.0, 0.0]
        self.on_ground = False
        self.stop_hits = 0          # number of steps in which a hard stop acted [count]
        self._deriv = self._make_deriv()

    # -- set-up -------------------------------------------------------------------------------
    def reset(self, p=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0),
              v=(0.0, 0.0, 0.0), rpm=(0.0, 0.0, 0.0, 0.0)):
        qn = np.asarray(q, dtype=float)
        qn = qn / np.linalg.norm(qn)
        self.s = [float(x) for x in (*p, *v, *qn, *w)]
        self.rpm = [float(x) for x in rpm]
        if self.rig != 'free':
            self.s[3:6] = [0.0, 0.0, 0.0]
        if self.rig == 'single_axis':
            self._project_single_axis()
        self.on_ground = False

    def _make_deriv(self):
        veh = self.veh
        spin = 1.0 if veh.spin >= 0 else -1.0
        b, d, lb = veh.b, spin * veh.d, veh.l * veh.b
        ixx, iyy, izz = veh.Ixx, veh.Iyy, veh.Izz
        m_inv, g = 1.0 / veh.mass, veh.g
        jr = spin * veh.J * RPM_TO_RAD_S if veh.gyroscopic else 0.0
        c_x, c_y, c_z = (iyy - izz) / ixx, (izz - ixx) / iyy, (ixx - iyy) / izz
        translate = self.rig == 'free'
        mask = (1.0, 1.0, 1.0)
        if self.rig == 'single_axis':
            mask = (1.0, 0.0, 0.0) if self.single_axis == 'roll' else (0.0, 1.0, 0.0)
        mx, my, mz = mask

        def deriv(s, o1, o2, o3, o4):
            vx, vy, vz, qw, qx, qy, qz, wx, wy, wz = s[3:13]
            s1, s2, s3, s4 = o1 * o1, o2 * o2, o3 * o3, o4 * o4
            tx = lb * (s4 - s2)
            ty = lb * (s3 - s1)
            tz = d * (-s1 + s2 - s3 + s4)
            if jr:
                orr = jr * (-o1 + o2 - o3 + o4)     # J Omega_r [kg m^2 rad/s]
                tx += orr * wy
                ty -= orr * wx
            dwx = mx * (tx / ixx + c_x * wy * wz)
            dwy = my * (ty / iyy + c_y * wz * wx)
            dwz = mz * (tz / izz + c_z * wx * wy)
            dqx = 0.5 * (qw * wx + qy * wz - qz * wy)
            dqy = 0.5 * (qw * wy + qz * wx - qx * wz)
            dqz = 0.5 * (qw * wz + qx * wy - qy * wx)
            dqw = -0.5 * (qx * wx + qy * wy + qz * wz)
            if translate:
                a = b * (s1 + s2 + s3 + s4) * m_inv
                dvx = a * 2.0 * (qx * qz + qw * qy)
                dvy = a * 2.0 * (qy * qz - qw * qx)
                dvz = a * (1.0 - 2.0 * (qx * qx + qy * qy)) - g
                return (vx, vy, vz, dvx, dvy, dvz, dqw, dqx, dqy, dqz, dwx, dwy, dwz)
            return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, dqw, dqx, dqy, dqz, dwx, dwy, dwz)

        return deriv

    # -- integration --------------------------------------------------------------------------
    def step(self, rpm_cmd, dt):
        """Advance by dt [s] with commanded rotor speeds rpm_cmd (4 floats, rpm) held."""
        c1, c2, c3, c4 = rpm_cmd
        o = self.rpm
        tau = self.mot.tau
        if tau > 0.0:
            eh = math.exp(-0.5 * dt / tau)
            ef = eh * eh
            oh = [c + (x - c) * eh for x, c in zip(o, rpm_cmd)]
            of = [c + (x - c) * ef for x, c in zip(o, rpm_cmd)]
            o0 = o
        else:
            o0 = oh = of = [c1, c2, c3, c4]
        f = self._deriv
        s = self.s
        h2 = 0.5 * dt
        k1 = f(s, *o0)
        s2 = [a + h2 * k for a, k in zip(s, k1)]
        k2 = f(s2, *oh)
        s3 = [a + h2 * k for a, k in zip(s, k2)]
        k3 = f(s3, *oh)
        s4 = [a + dt * k for a, k in zip(s, k3)]
        k4 = f(s4, *of)
        h6 = dt / 6.0
        s = [a + h6 * (p + 2.0 * (q + r) + u) for a, p, q, r, u in zip(s, k1, k2, k3, k4)]
        # |q|^2 summed x, y, z, w (the order fixes the rounding of the trajectory)
        n = 1.0 / math.sqrt(s[7] * s[7] + s[8] * s[8] + s[9] * s[9] + s[6] * s[6])
        s[6] *= n
        s[7] *= n
        s[8] *= n
        s[9] *= n
        self.s = s
        self.rpm = list(of)
        if self.rig == 'gimbal':
            self._gimbal_stops()
        elif self.rig == 'single_axis':
            self._single_axis_stops()
        elif self.ground_z is not None:
            self._ground_contact()

    def _gimbal_stops(self):
        s = self.s
        roll, pitch, yaw = to_euler_rpy(s[6:10])
        lim = self.limit
        if abs(roll) <= lim and abs(pitch) <= lim:
            return
        dr, dp, dy = body_to_euler_rates(roll, pitch, s[10], s[11], s[12])
        e = self.restitution
        if abs(roll) > lim:
            roll = math.copysign(lim, roll)
            if dr * roll > 0:
                dr = -e * dr
        if abs(pitch) > lim:
            pitch = math.copysign(lim, pitch)
            if dp * pitch > 0:
                dp = -e * dp
        s[6:10] = _floats(from_euler_rpy(roll, pitch, yaw))
        s[10:13] = _floats(euler_rates_to_body(roll, pitch, dr, dp, dy))
        self.stop_hits += 1

    def _project_single_axis(self):
        s = self.s
        roll, pitch, _ = to_euler_rpy(s[6:10])
        if self.single_axis == 'pitch':
            s[6:10] = _floats(from_euler_rpy(0.0, pitch, 0.0))
            s[10], s[12] = 0.0, 0.0
        else:
            s[6:10] = _floats(from_euler_rpy(roll, 0.0, 0.0))
            s[11], s[12] = 0.0, 0.0

    def _single_axis_stops(self):
        s = self.s
        i = 10 if self.single_axis == 'roll' else 11
        # Rotation about one fixed axis: angle = 2 atan2(q_axis, w).
        ang = 2.0 * math.atan2(s[7 + i - 10], s[6])
        if abs(ang) <= self.limit:
            return
        ang = math.copysign(self.limit, ang)
        if s[i] * ang > 0:
            s[i] = -self.restitution * s[i]
        s[6:10] = _floats(from_euler_rpy(ang, 0.0, 0.0) if i == 10
                          else from_euler_rpy(0.0, ang, 0.0))
        self.stop_hits += 1

    def _ground_contact(self):
        s = self.s
        if s[2] < self.ground_z:
            s[2] = self.ground_z
            s[3], s[4], s[5] = 0.0, 0.0, 0.0
            self.on_ground = True
        else:
            self.on_ground = False

    # -- kinematic override (scripted hand) ----------------------------------------------------
    def set_attitude(self, q, w):
        """Impose attitude q (w x y z) and body rate w [rad/s]; position held, velocity zero."""
        self.s[3:6] = [0.0, 0.0, 0.0]
        self.s[6:10] = [float(x) for x in q]
        self.s[10:13] = [float(x) for x in w]

    # -- read-out -----------------------------------------------------------------------------
    @property
    def p(self):
        return np.array(self.s[0:3])

    @property
    def v(self):
        return np.array(self.s[3:6])

    @property
    def q(self):
        return np.array(self.s[6:10])

    @property
    def w(self):
        return np.array(self.s[10:13])

    def euler(self):
        return to_euler_rpy(self.s[6:10])

    def thrust(self):
        """Total rotor thrust U1 [N] at the current rotor speeds."""
        return self.veh.b * sum(o * o for o in self.rpm)

    def torques(self):
        """Rotor torques (U2 l, U3 l, U4) [N m] without the gyroscopic term."""
        o1, o2, o3, o4 = (o * o for o in self.rpm)
        veh = self.veh
        spin = 1.0 if veh.spin >= 0 else -1.0
        return np.array([veh.l * veh.b * (o4 - o2), veh.l * veh.b * (o3 - o1),
                         spin * veh.d * (-o1 + o2 - o3 + o4)])

    def specific_force(self, kinematic=False):
        """What an accelerometer at the CG reads, in body axes [m/s^2] (+g up at rest).

        Free flight: rotor thrust / mass along body z. Rigs, the floor and the hand carry the
        vehicle at the CG, so the reading is the constraint force: R^T (0, 0, g).
        """
        if self.rig == 'free' and not self.on_ground and not kinematic:
            return np.array([0.0, 0.0, self.thrust() / self.veh.mass])
        r = to_rotation(self.s[6:10])
        return r[2, :] * self.veh.g

    def angular_momentum_world(self):
        """Body angular momentum I w expressed in world axes [kg m^2/s] (rotors excluded)."""
        veh = self.veh
        w = self.w
        return to_rotation(self.s[6:10]) @ (np.array([veh.Ixx, veh.Iyy, veh.Izz]) * w)

    def rotational_energy(self):
        veh = self.veh
        w = self.w
        return 0.5 * float(np.dot(np.array([veh.Ixx, veh.Iyy, veh.Izz]) * w, w))
