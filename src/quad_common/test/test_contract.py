"""The contract's geometric constants: the forward camera mount (REP-103: camera_optical
x right, y down, z forward; base_link FLU) and RC switch helper."""
import numpy as np
from quad_common import contract


def test_forward_camera_mount_maps_the_optical_axes_to_the_body():
    R = np.array(contract.R_BODY_CAM_FORWARD)
    np.testing.assert_allclose(R @ R.T, np.eye(3))
    assert np.linalg.det(R) == 1.0
    np.testing.assert_array_equal(R @ [0, 0, 1], [1, 0, 0])     # optical z: forward (+x)
    np.testing.assert_array_equal(R @ [1, 0, 0], [0, -1, 0])    # optical x: right (-y)
    np.testing.assert_array_equal(R @ [0, 1, 0], [0, 0, -1])    # optical y: down (-z)


def test_switch_high_at_the_threshold_and_absent_channels_low():
    ch = [1500] * 4 + [contract.RC_SWITCH_US, contract.RC_SWITCH_US - 1]
    assert contract.switch_high(ch, contract.RC_SOURCE)
    assert not contract.switch_high(ch, contract.RC_SHUTDOWN)
    assert not contract.switch_high(ch[:4], contract.RC_SOURCE)
