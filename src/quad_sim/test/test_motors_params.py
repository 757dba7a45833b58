"""Motor chain and vehicle parameters against the thesis's own numbers (THESIS.md §2)."""
import pathlib

import numpy as np
import pytest

from quad_sim.motors import check_command, command_to_rpm, pwm_to_rpm
from quad_sim.params import hover_pwm, hover_rpm, load_vehicle, MotorParams, VehicleParams

CONFIG = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'vehicle.yaml'

# Table 3.1: PWM [us], current [A], thrust [g], rpm
TABLE_3_1 = np.array([
    [1090, 0.3, 0, 1080], [1265, 1.4, 154, 3050], [1300, 1.8, 169, 3412],
    [1330, 2.2, 200, 3690], [1360, 2.6, 230, 3974], [1400, 3.3, 269, 4285],
    [1450, 4.4, 344, 4845], [1500, 5.6, 399, 5240], [1530, 6.2, 426, 5450],
    [1550, 7.1, 467, 5730]])


def test_yaml_matches_defaults():
    veh, mot = load_vehicle(CONFIG)
    assert veh == VehicleParams()
    assert mot == MotorParams()


def test_hover_needs_1395us_and_4250rpm():
    veh, mot = VehicleParams(), MotorParams()
    assert hover_rpm(veh) == pytest.approx(4250, abs=10)
    assert hover_pwm(veh, mot) == pytest.approx(1395, abs=1.0)
    # through the chain: four rotors at the hover pulse carry the weight
    rpm = pwm_to_rpm(hover_pwm(veh, mot), mot)
    assert 4 * veh.b * rpm ** 2 == pytest.approx(veh.mass * veh.g, rel=1e-9)


def test_fit_is_the_least_squares_line_of_table_3_1():
    pwm, rpm = TABLE_3_1[:, 0], TABLE_3_1[:, 3]
    slope, offset = np.polyfit(pwm, rpm, 1)
    mot = MotorParams()
    assert slope == pytest.approx(mot.pwm_slope, rel=1e-3)
    assert offset == pytest.approx(mot.pwm_offset, abs=2.0)


def test_table_3_1_reproduced_within_the_fit_error():
    veh, mot = VehicleParams(), MotorParams()
    pwm, thrust_g, rpm = TABLE_3_1[:, 0], TABLE_3_1[:, 2], TABLE_3_1[:, 3]
    model_rpm = pwm_to_rpm(pwm, mot)
    sigma_rpm = np.sqrt(np.mean((rpm - (mot.pwm_slope * pwm + mot.pwm_offset)) ** 2))
    assert sigma_rpm < 100.0          # the fit's own scatter (~89 rpm)
    assert np.all(np.abs(model_rpm - rpm) <= 2.0 * sigma_rpm)
    # thrust: scatter of F = b Omega^2 on the measured rpm, plus the rpm scatter propagated
    f_meas = thrust_g * 1e-3 * 9.81
    sigma_f = np.sqrt(np.mean((f_meas - veh.b * rpm ** 2) ** 2))
    sigma_tot = np.sqrt(sigma_f ** 2 + (2 * veh.b * model_rpm * sigma_rpm) ** 2)
    err = veh.b * model_rpm ** 2 - f_meas
    assert np.all(np.abs(err) <= 3.0 * sigma_tot), err / sigma_tot
    # the thesis's check value: 1550 us -> ~5730 rpm -> ~467 g
    assert veh.b * 5730 ** 2 / 9.81 * 1e3 == pytest.approx(467, rel=0.03)


def test_arming_threshold_and_clamps():
    mot = MotorParams()
    assert pwm_to_rpm(1039.9, mot) == 0.0
    assert pwm_to_rpm(1040.0, mot) == pytest.approx(9.829 * 1040 - 9463)
    assert pwm_to_rpm(2000.0, mot) == mot.rpm_max
    assert pwm_to_rpm(900.0, mot) == 0.0
    assert command_to_rpm([1500] * 4, False, mot) == (0.0,) * 4
    assert command_to_rpm([1000, 1040, 1500, 2000], True, mot) == pytest.approx(
        (0.0, 9.829 * 1040 - 9463, 9.829 * 1500 - 9463, mot.rpm_max))


def test_check_command():
    assert check_command([1500, 1500, 1500, 1500]) is None
    assert check_command([float('nan'), 1500, 1500, 1500]) is not None
    assert check_command([1500, 1500, 1500]) is not None
    assert check_command([1500, 2500, 1500, 1500]) is not None
    assert check_command([0, 0, 0, 0]) is not None
    assert check_command([0, 0, 0, 0], armed=False) is None
    assert check_command('abcd') is not None


def test_bad_yaml_rejected(tmp_path):
    p = tmp_path / 'v.yaml'
    p.write_text('vehicle: {mass: 1.0, wings: 2}\n')
    with pytest.raises(ValueError):
        load_vehicle(p)
    p.write_text('motor: {tau: -1}\n')
    with pytest.raises(ValueError):
        load_vehicle(p)
