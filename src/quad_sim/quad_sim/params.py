"""Vehicle parameters of the simulated quadrotor (thesis Table 3.2 and the Table 3.1 motor fit).

The defaults are the thesis vehicle; `config/vehicle.yaml` holds the same values with units and
`load_vehicle()` reads it. Rotor speeds are in rpm throughout, because the thesis coefficients
b and d are given per rpm^2; only the gyroscopic term converts to rad/s.
"""
from dataclasses import dataclass, fields, replace
import math
import pathlib

import yaml

RPM_TO_RAD_S = 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class VehicleParams:
    mass: float = 1.045          # total mass [kg]
    Ixx: float = 10.35e-3        # roll inertia [kg m^2]
    Iyy: float = 11.41e-3        # pitch inertia [kg m^2]
    Izz: float = 17.66e-3        # yaw inertia [kg m^2]
    J: float = 3.94e-5           # rotor inertia about its spin axis [kg m^2]
    b: float = 1.42e-7           # thrust coefficient F_i = b Omega_i^2 [N/rpm^2]
    d: float = 1.05e-8           # yaw drag coefficient Q_i = d Omega_i^2 [N m/rpm^2]
    l: float = 0.211             # arm length [m]
    g: float = 9.81              # gravity [m/s^2]
    gyroscopic: bool = True      # rotor gyroscopic term on/off [-]
    spin: int = 1                # +1: rotors 1/3 (front, rear) spin counter-clockwise seen
    #                              from above, 2/4 clockwise (the thesis); -1: the reverse
    #                              (ArduCopter's '+' frame) [-]


@dataclass(frozen=True)
class MotorParams:
    pwm_slope: float = 9.829     # Table 3.1 fit: Omega = slope * PWM + offset [rpm/us]
    pwm_offset: float = -9463.0  # [rpm]
    pwm_arm: float = 1040.0      # arming threshold; below it the rotor stops [us]
    rpm_max: float = 9900.0      # upper clamp (890 kV x 11.1 V no-load) [rpm]
    tau: float = 0.05            # first-order lag time constant [s]; 0 = no lag (thesis)


def _build(cls, section):
    names = {f.name for f in fields(cls)}
    unknown = set(section) - names
    if unknown:
        raise ValueError(f'unknown {cls.__name__} keys: {sorted(unknown)}')
    obj = cls()
    kw = {}
    for f in fields(cls):
        if f.name in section:
            kw[f.name] = type(getattr(obj, f.name))(section[f.name])
    return replace(obj, **kw)


def load_vehicle(path=None):
    """Read (VehicleParams, MotorParams) from a YAML file with `vehicle:` / `motor:` sections.

    path None -> the defaults (identical to config/vehicle.yaml).
    """
    if path is None:
        return VehicleParams(), MotorParams()
    data = yaml.safe_load(pathlib.Path(path).read_text()) or {}
    veh = _build(VehicleParams, data.get('vehicle', {}) or {})
    mot = _build(MotorParams, data.get('motor', {}) or {})
    if veh.mass <= 0 or min(veh.Ixx, veh.Iyy, veh.Izz) <= 0 or veh.b <= 0:
        raise ValueError('mass, inertias and b must be positive')
    if mot.tau < 0:
        raise ValueError('motor tau must be >= 0')
    if veh.spin not in (1, -1):
        raise ValueError(f'vehicle spin must be 1 or -1, got {veh.spin}')
    return veh, mot


def hover_rpm(veh):
    """Rotor speed at which four rotors carry the weight [rpm] (THESIS.md §2: ~4250 rpm)."""
    return math.sqrt(veh.mass * veh.g / (4.0 * veh.b))


def hover_pwm(veh, mot):
    """ESC pulse width giving hover_rpm through the Table 3.1 fit [us] (~1395 us)."""
    return (hover_rpm(veh) - mot.pwm_offset) / mot.pwm_slope
