"""ESC + motor chain: PWM pulse width -> commanded rotor speed (thesis Table 3.1 fit).

Omega_cmd = pwm_slope * PWM + pwm_offset, clamped to [0, rpm_max]; PWM below the arming
threshold (1040 us) stops the rotor. The first-order lag dOmega/dt = (Omega_cmd - Omega) / tau
is integrated together with the rigid body in `dynamics.py` (tau = 0: Omega follows at once,
which is the thesis model).
"""
import math

import numpy as np
from quad_common.contract import PWM_MAX_US, PWM_MIN_US

PWM_VALID_MIN = float(PWM_MIN_US)  # contract range of MotorCommand.pwm_us [us]
PWM_VALID_MAX = float(PWM_MAX_US)


def pwm_to_rpm(pwm, mot):
    """Commanded rotor speed [rpm] for pulse widths `pwm` [us] (scalar or array)."""
    pwm = np.asarray(pwm, dtype=float)
    rpm = np.clip(mot.pwm_slope * pwm + mot.pwm_offset, 0.0, mot.rpm_max)
    return np.where(pwm < mot.pwm_arm, 0.0, rpm)


def rpm_to_pwm(rpm, mot):
    """Inverse of the fit (no clamping) [us]."""
    return (np.asarray(rpm, dtype=float) - mot.pwm_offset) / mot.pwm_slope


def command_to_rpm(pwm4, armed, mot):
    """Four commanded rotor speeds [rpm] as a tuple of floats; disarmed -> all stopped."""
    if not armed:
        return (0.0, 0.0, 0.0, 0.0)
    out = []
    for p in pwm4:
        p = float(p)
        if p < mot.pwm_arm:
            out.append(0.0)
        else:
            out.append(min(max(mot.pwm_slope * p + mot.pwm_offset, 0.0), mot.rpm_max))
    return tuple(out)


def check_command(pwm4, armed=True):
    """Return None if a command is usable, else a short reason string.

    A disarmed command is always usable (it stops the rotors); an armed one needs exactly four
    finite pulse widths inside the contract's 1000..2000 us range.
    """
    try:
        vals = [float(p) for p in pwm4]
    except (TypeError, ValueError):
        return 'pwm_us is not a sequence of numbers'
    if len(vals) != 4:
        return f'pwm_us has {len(vals)} entries, expected 4'
    if not armed:
        return None
    if not all(math.isfinite(v) for v in vals):
        return 'pwm_us contains NaN or infinity'
    if any(v < PWM_VALID_MIN or v > PWM_VALID_MAX for v in vals):
        return (f'pwm_us {vals} outside {PWM_VALID_MIN:.0f}..{PWM_VALID_MAX:.0f} us')
    return None
