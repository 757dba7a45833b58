"""Physics of the rigid-body model: free fall, hover, conservation laws, torques, rigs."""
from dataclasses import replace
import math

import numpy as np
import pytest

from quad_common.rotations import from_euler_rpy, to_rotation
from quad_sim.dynamics import Quadrotor
from quad_sim.params import hover_rpm, MotorParams, RPM_TO_RAD_S, VehicleParams

VEH = VehicleParams()
MOT = MotorParams()
MOT0 = replace(MOT, tau=0.0)


def run(quad, rpm, seconds, dt=1e-3):
    for _ in range(int(round(seconds / dt))):
        quad.step(rpm, dt)


def test_free_fall():
    quad = Quadrotor(VEH, MOT, 'free')
    quad.reset(p=(0, 0, 10.0), v=(1.0, 0, 0))
    run(quad, (0.0,) * 4, 1.0)
    assert quad.p == pytest.approx([1.0, 0.0, 10.0 - 0.5 * VEH.g], abs=1e-9)
    assert quad.v == pytest.approx([1.0, 0.0, -VEH.g], abs=1e-9)
    assert quad.specific_force() == pytest.approx([0, 0, 0], abs=1e-12)


@pytest.mark.parametrize('mot', [MOT0, MOT])
def test_hover_equilibrium(mot):
    h = hover_rpm(VEH)
    quad = Quadrotor(VEH, mot, 'free')
    quad.reset(p=(0, 0, 1.0), rpm=(h,) * 4)
    run(quad, (h,) * 4, 5.0)
    assert quad.p == pytest.approx([0, 0, 1.0], abs=1e-9)
    assert np.abs(quad.w).max() < 1e-12
    assert quad.specific_force() == pytest.approx([0, 0, VEH.g], rel=1e-12)


def test_motor_lag_first_order():
    quad = Quadrotor(VEH, MOT, 'gimbal')
    quad.reset()
    run(quad, (4000.0,) * 4, MOT.tau)
    assert quad.rpm[0] == pytest.approx(4000 * (1 - math.exp(-1)), rel=1e-9)


def test_torque_free_spin_conserves_momentum_and_energy():
    quad = Quadrotor(VEH, MOT, 'free')
    quad.reset(p=(0, 0, 50.0), q=from_euler_rpy(0.3, -0.2, 1.0), w=(2.0, 6.0, -1.5))
    l0, e0 = quad.angular_momentum_world(), quad.rotational_energy()
    run(quad, (0.0,) * 4, 10.0)
    l1, e1 = quad.angular_momentum_world(), quad.rotational_energy()
    assert np.linalg.norm(l1 - l0) / np.linalg.norm(l0) < 1e-7
    assert abs(e1 - e0) / e0 < 1e-7


def test_gyroscopic_term_conserves_total_momentum():
    """With b = d = 0 the spinning rotors exert no torque: body + rotor momentum is conserved.

    This fixes the sign of the J term relative to the spin directions implied by U4.
    """
    veh = replace(VEH, b=0.0, d=0.0)
    quad = Quadrotor(veh, MOT0, 'free')
    rpm = (3000.0, 5000.0, 3000.0, 5000.0)
    quad.reset(p=(0, 0, 50.0), w=(1.0, -0.5, 0.3), rpm=rpm)
    omega_r = (-rpm[0] + rpm[1] - rpm[2] + rpm[3]) * RPM_TO_RAD_S

    def total():
        r = to_rotation(quad.q)
        h_rotor = np.array([0.0, 0.0, -VEH.J * omega_r])
        return r @ (np.array([VEH.Ixx, VEH.Iyy, VEH.Izz]) * quad.w + h_rotor)

    l0 = total()
    run(quad, rpm, 5.0)
    assert np.linalg.norm(total() - l0) / np.linalg.norm(l0) < 1e-7
    # the term is not negligible here: without it the body momentum alone changes
    assert np.linalg.norm(quad.angular_momentum_world() - l0) > 1e-3


@pytest.mark.parametrize('axis,rotors,sign', [
    ('roll', (3, 1), 1.0), ('pitch', (2, 0), 1.0), ('yaw', (1, 3), 1.0)])
def test_step_torque_matches_linear_model(axis, rotors, sign):
    """phi'' = (l/Ixx) U2 (THESIS.md §2, linearised about hover), likewise pitch and yaw."""
    h = hover_rpm(VEH)
    dw = 60.0
    rpm = [h] * 4
    # keep the pair's sum of squares, so neither thrust nor yaw torque changes
    rpm[rotors[0]] = math.sqrt(h * h + 2 * h * dw)
    rpm[rotors[1]] = math.sqrt(h * h - 2 * h * dw)
    if axis == 'yaw':    # keep roll/pitch balanced: raise both of 2/4, lower both of 1/3
        rpm = [h - dw, h + dw, h - dw, h + dw]
    quad = Quadrotor(VEH, MOT0, 'free')
    quad.reset(p=(0, 0, 10.0), rpm=rpm)
    o = np.array(rpm) ** 2
    if axis == 'roll':
        acc = VEH.l * VEH.b * (o[3] - o[1]) / VEH.Ixx
    elif axis == 'pitch':
        acc = VEH.l * VEH.b * (o[2] - o[0]) / VEH.Iyy
    else:
        acc = VEH.d * (-o[0] + o[1] - o[2] + o[3]) / VEH.Izz
    t = 0.3
    run(quad, tuple(rpm), t)
    ang = dict(zip(('roll', 'pitch', 'yaw'), quad.euler()))
    expected = sign * 0.5 * acc * t * t
    assert abs(expected) > math.radians(1.0)
    assert ang[axis] == pytest.approx(expected, rel=0.01)
    for other in {'roll', 'pitch', 'yaw'} - {axis}:
        assert abs(ang[other]) < 1e-3 * abs(expected)


def test_rotor_geometry_signs():
    """Front rotor stronger -> nose up (negative pitch about +y); left stronger -> roll right."""
    h = hover_rpm(VEH)
    quad = Quadrotor(VEH, MOT0, 'gimbal')
    quad.reset()
    run(quad, (h + 100, h, h, h), 0.1)
    assert quad.euler()[1] < 0
    quad.reset()
    run(quad, (h, h, h, h + 100), 0.1)
    assert quad.euler()[0] > 0


@pytest.mark.parametrize('up,down,axis', [(3, 1, 0), (1, 3, 0), (2, 0, 1), (0, 2, 1)])
def test_gimbal_hard_stops(up, down, axis):
    h = hover_rpm(VEH)
    rpm = [h] * 4
    rpm[up] = math.sqrt(h * h + 2 * h * 500)
    rpm[down] = math.sqrt(h * h - 2 * h * 500)
    quad = Quadrotor(VEH, MOT, 'gimbal', rig_limit_deg=20.0)
    quad.reset(p=(0.5, 0.2, 1.0))
    worst = 0.0
    for _ in range(3000):
        quad.step(tuple(rpm), 1e-3)
        worst = max(worst, abs(quad.euler()[axis]))
    assert worst <= math.radians(20.0) + 1e-9
    assert abs(quad.euler()[axis]) == pytest.approx(math.radians(20.0), abs=1e-6)
    assert quad.stop_hits > 0
    assert quad.p == pytest.approx([0.5, 0.2, 1.0])          # pivot fixed


def test_gimbal_yaw_free():
    quad = Quadrotor(VEH, MOT0, 'gimbal')
    quad.reset(w=(0, 0, 2.0))
    run(quad, (0.0,) * 4, 2.0)
    assert quad.euler()[2] == pytest.approx(4.0 - 2 * math.pi, abs=1e-9)


def test_accelerometer_reads_g_up_on_the_rig():
    quad = Quadrotor(VEH, MOT, 'gimbal')
    quad.reset()
    run(quad, (hover_rpm(VEH) * 1.3,) * 4, 0.5)      # thrust does not matter on the pivot
    assert quad.specific_force() == pytest.approx([0, 0, VEH.g], abs=1e-12)
    q = from_euler_rpy(0.0, math.radians(10.0), 0.0)   # nose down 10 deg
    quad.reset(q=q)
    f = quad.specific_force()
    assert f == pytest.approx([-VEH.g * math.sin(math.radians(10)), 0,
                               VEH.g * math.cos(math.radians(10))], abs=1e-12)


def test_single_axis_locks_the_others():
    h = hover_rpm(VEH)
    quad = Quadrotor(VEH, MOT0, 'single_axis', single_axis='pitch')
    quad.reset()
    run(quad, (h, h + 100, h + 50, h - 100), 0.5)    # roll and yaw torques present
    roll, pitch, yaw = quad.euler()
    assert abs(roll) < 1e-12 and abs(yaw) < 1e-12
    assert pitch > math.radians(1.0)
    assert abs(pitch) <= math.radians(20.0) + 1e-9


def test_floor_contact():
    quad = Quadrotor(VEH, MOT, 'free', ground_z=0.0)
    quad.reset(p=(0, 0, 0.1))
    run(quad, (0.0,) * 4, 1.0)
    assert quad.p[2] == 0.0 and quad.on_ground
    assert quad.specific_force() == pytest.approx([0, 0, VEH.g])
    run(quad, (hover_rpm(VEH) * 1.2,) * 4, 1.0)
    assert quad.p[2] > 0.1 and not quad.on_ground
