"""Frame changes between the contract (REP-103) and the aerospace convention of ArduPilot.

Contract: world 'map' ENU (x east, y north, z up), body 'base_link' FLU (x forward, y left,
z up). ArduPilot / MAVLink: world NED (x north, y east, z down), body FRD (x forward, y right,
z down). Both changes are proper rotations (determinant +1), each its own inverse:
  ENU <- NED:  (x, y, z) -> (y, x, -z)      180 deg about (1, 1, 0)/sqrt(2)
  FLU <- FRD:  (x, y, z) -> (x, -y, -z)     180 deg about x
so q_ENU_FLU = q_ENU_NED * q_NED_FRD * q_FRD_FLU (quaternions w-first, quad_common.rotations).

ArduCopter's '+' frame (AP_MotorsMatrix, FRAME_TYPE 0): motor 1 right, 2 left, 3 front,
4 back, servo output n driving motor n; motors 1 and 2 spin counter-clockwise seen from above,
3 and 4 clockwise. The contract's rotor order is 1 front, 2 right, 3 rear, 4 left.
"""
import math

import numpy as np

from . import contract
from . import rotations as rot

# Rotation matrices of the frame changes (both symmetric and their own inverse).
R_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
R_FLU_FRD = np.diag([1.0, -1.0, -1.0])

_S = math.sqrt(0.5)
Q_ENU_NED = np.array([0.0, _S, _S, 0.0])     # w-first
Q_FRD_FLU = np.array([0.0, 1.0, 0.0, 0.0])   # w-first

# Contract rotor i (0-based, quad_common.contract ROTOR_*) is ArduCopter '+' motor
# ARDUCOPTER_PLUS_MOTOR_FOR_ROTOR[i] (1-based servo output): 3, 1, 4, 2.
_ARDUCOPTER_PLUS_MOTOR = {contract.ROTOR_FRONT: 3, contract.ROTOR_RIGHT: 1,
                          contract.ROTOR_REAR: 4, contract.ROTOR_LEFT: 2}
ARDUCOPTER_PLUS_MOTOR_FOR_ROTOR = tuple(_ARDUCOPTER_PLUS_MOTOR[i] for i in range(4))
ARDUCOPTER_PLUS_SPIN = -1   # quad_sim VehicleParams.spin of that frame (front/rear clockwise)


def ned_to_enu(v):
    """World vector NED -> ENU (also ENU -> NED)."""
    x, y, z = v
    return np.array([y, x, -z], dtype=float)


enu_to_ned = ned_to_enu


def frd_to_flu(v):
    """Body vector FRD -> FLU (also FLU -> FRD)."""
    x, y, z = v
    return np.array([x, -y, -z], dtype=float)


flu_to_frd = frd_to_flu


def q_ned_frd_to_enu_flu(q_ned_frd):
    """Attitude of FRD in NED -> attitude of FLU in ENU (both w-first, canonical sign)."""
    return rot.canonical(rot.mul(rot.mul(Q_ENU_NED, q_ned_frd), Q_FRD_FLU))


# Both frame-change quaternions are their own inverse up to sign.
q_enu_flu_to_ned_frd = q_ned_frd_to_enu_flu


def servo_to_rotors(servo_us, motor_for_rotor=ARDUCOPTER_PLUS_MOTOR_FOR_ROTOR):
    """ArduCopter servo outputs 1..N [us] -> the contract's rotor order (front, right, rear,
    left) [us]."""
    return [servo_us[m - 1] for m in motor_for_rotor]
