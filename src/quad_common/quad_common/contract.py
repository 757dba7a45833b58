"""Constants of the interface contract (docs/CONTRACT.md), named once.

RC map of quad_interfaces/RcChannels (index 0 = channel 1) and rotor order of
quad_interfaces/MotorCommand (index 0 = rotor 1 = front), FLU body axes; the forward camera
mount and standard gravity.
"""
# RC channel indices into RcChannels.channels_us
RC_ROLL = 0
RC_PITCH = 1
RC_THROTTLE = 2
RC_YAW = 3
RC_SOURCE = 4          # attitude source: < RC_SWITCH_US IMU, >= RC_SWITCH_US vision
RC_SHUTDOWN = 5        # vision-computer shutdown request: >= RC_SWITCH_US
RC_CHANNELS = 6        # channels the contract defines

RC_CENTER_US = 1500.0  # centred stick = 0 reference [us]
RC_HALF_RANGE_US = 500.0   # full stick deflection from centre [us]
RC_SWITCH_US = 1500    # a two-position switch is high at or above this [us]
RC_THROTTLE_STOP_US = 1040  # throttle at or below: motors stopped [us]

# MotorCommand.pwm_us indices ('+' quadrotor, thesis order)
ROTOR_FRONT = 0        # +x
ROTOR_RIGHT = 1        # -y
ROTOR_REAR = 2         # -x
ROTOR_LEFT = 3         # +y
PWM_MIN_US = 1000
PWM_MAX_US = 2000

# camera_optical (x right, y down, z forward) -> base_link (FLU) of a forward-looking camera:
# its columns are the optical axes in the body (REP-103)
R_BODY_CAM_FORWARD = ((0.0, 0.0, 1.0), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0))

STANDARD_GRAVITY = 9.80665  # [m/s^2]: the DCM's default |g| and MAVLink's milli-g unit


def switch_high(channels_us, index):
    """Whether the two-position switch on channel `index` is high (absent = low)."""
    return len(channels_us) > index and channels_us[index] >= RC_SWITCH_US
