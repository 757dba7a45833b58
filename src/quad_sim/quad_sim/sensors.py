"""IMU, magnetometer and barometer models with seeded noise (np.random.Generator).

Noise is specified as densities, so the per-sample standard deviation follows the sample rate:
sigma_sample = density * sqrt(rate). Biases start from a seeded draw and follow a random walk
b_{k+1} = b_k + sigma_rw * sqrt(dt) * n_k. Defaults are in the range of the thesis's ArduIMU
(IDG-500 gyros, ADXL335 accelerometers), HMC5843 magnetometer and BMP085 barometer.
"""
from dataclasses import dataclass
import math

import numpy as np
from quad_common.rotations import to_rotation


@dataclass
class ImuNoise:
    gyro_noise_density: float = 3.0e-4     # gyro white noise [rad/s/sqrt(Hz)]
    gyro_bias_init: float = 0.005          # std of the initial gyro bias per axis [rad/s]
    gyro_bias_walk: float = 2.0e-5         # gyro bias random walk [rad/s^2/sqrt(Hz)]
    accel_noise_density: float = 3.0e-3    # accel white noise [m/s^2/sqrt(Hz)]
    accel_bias_init: float = 0.05          # std of the initial accel bias per axis [m/s^2]
    accel_bias_walk: float = 1.0e-4        # accel bias random walk [m/s^3/sqrt(Hz)]


class Imu:
    """3-axis gyro + accelerometer at the CG, body (FLU) axes."""

    def __init__(self, noise, rate_hz, rng):
        self.noise = noise
        self.rate = float(rate_hz)
        self.dt = 1.0 / self.rate
        self.rng = rng
        self.gyro_bias = (rng.standard_normal(3) * noise.gyro_bias_init).tolist()     # [rad/s]
        self.accel_bias = (rng.standard_normal(3) * noise.accel_bias_init).tolist()   # [m/s^2]
        sq = math.sqrt(self.rate)
        self._sig_g = noise.gyro_noise_density * sq       # per-sample white noise std
        self._sig_a = noise.accel_noise_density * sq
        sdt = math.sqrt(self.dt)
        self._walk_g = noise.gyro_bias_walk * sdt          # per-sample bias increment std
        self._walk_a = noise.accel_bias_walk * sdt

    def sample(self, omega, specific_force):
        """(gyro [rad/s], accel [m/s^2]) arrays for true body rate and specific force (3 each).

        Scalar arithmetic on purpose: this runs at every IMU tick and small numpy ops cost more.
        """
        n = self.rng.standard_normal(12).tolist()
        sg, sa = self._sig_g, self._sig_a
        bg, ba = self.gyro_bias, self.accel_bias
        gyro = (omega[0] + bg[0] + n[0] * sg, omega[1] + bg[1] + n[1] * sg,
                omega[2] + bg[2] + n[2] * sg)
        accel = (specific_force[0] + ba[0] + n[3] * sa, specific_force[1] + ba[1] + n[4] * sa,
                 specific_force[2] + ba[2] + n[5] * sa)
        wg, wa = self._walk_g, self._walk_a
        self.gyro_bias = [bg[0] + n[6] * wg, bg[1] + n[7] * wg, bg[2] + n[8] * wg]
        self.accel_bias = [ba[0] + n[9] * wa, ba[1] + n[10] * wa, ba[2] + n[11] * wa]
        return np.array(gyro), np.array(accel)


def earth_field_enu(total_t=48e-6, inclination_deg=60.0, declination_deg=0.0):
    """Earth magnetic field in ENU [T]: horizontal part towards magnetic north, dipping down."""
    inc = math.radians(inclination_deg)
    dec = math.radians(declination_deg)
    h = total_t * math.cos(inc)
    return np.array([h * math.sin(dec), h * math.cos(dec), -total_t * math.sin(inc)])


class Magnetometer:
    def __init__(self, field_enu, noise_std_t, rng, hard_iron_t=(0.0, 0.0, 0.0)):
        self.field = np.asarray(field_enu, dtype=float)    # world field [T]
        self.noise = float(noise_std_t)                    # white noise per sample [T]
        self.hard_iron = np.asarray(hard_iron_t, float)    # constant body-frame offset [T]
        self.rng = rng

    def sample(self, q):
        """Field in body axes [T] for attitude q (w x y z, body -> world)."""
        return (to_rotation(q).T @ self.field + self.hard_iron
                + self.rng.standard_normal(3) * self.noise)


def isa_pressure(alt_m):
    """International Standard Atmosphere static pressure [Pa] at geometric altitude [m]."""
    return 101325.0 * (1.0 - 2.25577e-5 * alt_m) ** 5.25588


class Barometer:
    def __init__(self, ground_alt_m, noise_std_pa, rng):
        self.ground_alt = float(ground_alt_m)   # altitude of the world origin above MSL [m]
        self.noise = float(noise_std_pa)        # white noise per sample [Pa]
        self.rng = rng

    def sample(self, z_m):
        return isa_pressure(self.ground_alt + z_m) + self.rng.standard_normal() * self.noise
