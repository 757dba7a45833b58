"""The parameters of vslam_node and camera_node, one table each (pure Python, no ROS).

These tables are the single source of every default: `slam.VslamConfig` and
`gyro_slam.GyroConfig` take their defaults from FILTER and GYRO, the nodes declare their
parameters from VSLAM_NODE / CAMERA_NODE (quad_common.node.declare), and config/vslam.yaml,
config/camera.yaml and the README's parameter tables are written from them
by `shipped` (scripts/write_params.py rewrites them); test/test_params.py checks that they
are equal.
"""
import pathlib

from quad_common.params import defaults, markdown, Param, Shipped, yaml_text

# The filter (thesis ch. 4): node parameter name = slam.VslamConfig field.
FILTER = (
    Param('max_features', 25, 'features in the state at most', 'count', (1, 200)),
    Param('min_visible', 12, 'add features when fewer are predicted visible', 'count',
          (1, 100)),
    Param('max_new_per_frame', 6, 'features initialised per frame at most', 'count', (1, 50)),
    Param('topup_retry_frames', 4, 'frames to wait after a top-up (map not full, enough '
          'visible) found no usable corner; 0 = retry every frame', 'count', (0, 1000)),
    Param('rho0', 0.1, 'initial inverse depth', '1/unit', (1e-4, 10.0)),
    Param('rho_var', 0.5, 'initial inverse-depth variance', '1/unit^2', (1e-6, 100.0)),
    Param('pixel_var', 1.0, 'measurement noise R', 'px^2', (1e-4, 100.0)),
    Param('sigma_a', 10.0, 'linear acceleration noise', 'unit/s^2', (1e-6, 1000.0)),
    Param('sigma_alpha', 12.0, 'angular acceleration noise', 'rad/s^2', (1e-6, 1000.0)),
    Param('noise_dt_ref', 1.0 / 30.0, 'the noise sigmas hold at this frame interval, scaled '
          'as continuous noise at other rates; 0 = the thesis per-frame form', 's',
          (0.0, 10.0)),
    Param('init_v_std', 3.0, 'initial velocity std', 'unit/s', (0.0, 100.0)),
    Param('init_w_std', 1.0, 'initial angular-rate std', 'rad/s', (0.0, 100.0)),
    Param('patch_half', 10, 'patch half size (10 -> 21x21 patches)', 'px', (3, 40)),
    Param('patch_warp', True, 'warp patches by the predicted camera rotation'),
    Param('ncc_min', 0.80, 'accept NCC peaks at or above', '', (0.0, 1.0)),
    Param('unique_margin', 0.1, 'reject a match when another correlation peak in the search '
          'ellipse scores within this of the best (repeated texture); 0 = off', '',
          (0.0, 1.0)),
    Param('distinct_radius', 30.0, 'new features need no repeat of their patch this near; '
          '0 = off', 'px', (0.0, 500.0)),
    Param('chi2_search', 5.991, 'search ellipse chi^2 (2 dof; 5.991 = 95 %)', '',
          (0.1, 100.0)),
    Param('chi2_gate', 9.21, 'innovation gate chi^2 (2 dof; 9.21 = 99 %)', '', (0.1, 1000.0)),
    Param('max_search_half', 50.0, 'search box half size limit', 'px', (2.0, 1000.0)),
    Param('fail_score', 10.0, 'score added when predicted visible and not found', '',
          (0.0, 1000.0)),
    Param('delete_attempts', 10, 'searches before the match-ratio test', 'count', (1, 10000)),
    Param('delete_ratio', 0.5, 'delete when matched / attempts falls below this', '',
          (0.0, 1.0)),
    Param('delete_consecutive', 6, 'delete after this many failed searches in a row', 'count',
          (1, 10000)),
    Param('min_feature_distance', 25.0, 'new features this far from the predicted ones', 'px',
          (1.0, 500.0)),
    Param('detect_quality', 0.02, 'goodFeaturesToTrack quality level', '', (1e-4, 1.0)),
    Param('cartesian_conversion', False, 'convert low-linearity features to XYZ'),
    Param('linearity_threshold', 0.1, "Civera's linearity index threshold", '', (0.0, 10.0)),
    Param('lost_frames', 8, 'frames with nothing matched before LOST', 'count', (1, 10000)),
    Param('nis_lost', 40.0, 'mean NIS above this ...', '', (1.0, 1e6)),
    Param('nis_lost_frames', 4, '... for this many frames in a row -> LOST', 'count',
          (1, 10000)),
    Param('image_time_std', 0.01, 'std of when a feature was seen relative to its frame '
          "stamp (exposure, rolling-shutter readout, stamp jitter): adds (this x the feature's "
          'predicted pixel velocity)^2 along the image motion to the measurement noise; 0 = '
          'pixel_var alone (the thesis)', 's', (0.0, 1.0)),
    Param('image_rotation', True, 'measure the rotation rate between consecutive frames by '
          'aligning small blurred copies of the whole images (constant-velocity model): the '
          'prediction follows sudden turns; false = the thesis prediction'),
    Param('image_rotation_std', 0.008, 'std of that rotation per frame', 'rad', (1e-5, 1.0)),
    Param('image_rotation_max_residual', 0.5, 'an alignment that leaves a larger RMS of the '
          'normalised intensity difference gives no measurement', '', (0.0, 10.0)),
)

# Both nodes of the vision path (quad_common.node.set_priority).
PRIORITY = (
    Param('rt_priority', 10, "SCHED_FIFO priority of the node's threads (1..99): a frame is "
          'processed ahead of every normal process; 0 = normal scheduling at nice. Needs '
          'CAP_SYS_NICE or an rtprio limit, else a warning and nice', '', (0, 99)),
    Param('nice', -10, "nice value of the node's threads when rt_priority is 0 or refused: "
          'below 0 weighs the vision path above normal processes; needs CAP_SYS_NICE or a nice '
          'limit, else a warning and the normal priority', '', (-20, 19)),
)

# The node itself (camera mounting, alignment to the IMU, outputs, filter choice).
NODE = (
    Param('camera_mount_rpy_deg', [0.0, 0.0, 0.0], 'camera mount rotation about body x y z '
          'applied to the forward-looking camera_optical mount', 'deg'),
    Param('align_on_start', False, "align a frame's attitude to the /imu/data orientation of "
          'its own stamp: the first frame once /imu/data has started (see align_delay)'),
    Param('align_delay', 0.0, 'align_on_start: align at the first frame this long (stamp time) '
          'after the first image, once /imu/data has started, so the IMU estimate has settled',
          's', (0.0, 1e6)),
    Param('imu_max_age', 0.5, 'IMU attitude older than this (vs the image stamp) is not used',
          's', (0.0, 1e6)),
    Param('map_frame', 'map', 'map frame'),
    Param('map_publish_every', 5, 'publish /vslam/map every n processed frames', 'count',
          (1, 10000)),
    Param('motion_model', 'constant_velocity', "'constant_velocity' (the thesis) or 'gyro' "
          '(attitude propagated with the bias-estimated /imu/data_raw gyro; /vslam/pose_fast '
          'at the IMU rate)'),
    *PRIORITY,
)
MOTION_MODELS = ('constant_velocity', 'gyro')

# Beyond the thesis (gyro_slam.GyroConfig; field names in GYRO_FIELDS where they differ).
GYRO = (
    Param('gyro_noise', 1.0e-3, 'gyro white-noise density in the filter', 'rad/s/sqrt(Hz)',
          (1e-7, 1.0)),
    Param('gyro_scale_noise', 0.1, "relative error of the gyro's rotation against the images' "
          '(scale factor, axis misalignment to the camera, the parallax of a rotation about a '
          'point behind the camera): rate noise of this fraction of the rate, over a frame '
          'interval; 0 = the white noise alone', '', (0.0, 1.0)),
    Param('gyro_bias_walk', 1.0e-4, 'gyro bias random walk', 'rad/s^2/sqrt(Hz)', (0.0, 1.0)),
    Param('gyro_init_bias_std', 0.1, 'initial gyro bias std; MEMS gyros start several deg/s '
          "off (EuRoC's ADIS16448: 4.5 deg/s)", 'rad/s', (0.0, 1.0)),
    Param('latency_compensation', True, 'gyro model: apply each frame at its capture stamp '
          'through the IMU buffer'),
    Param('imu_buffer_s', 1.0, 'IMU history kept for late frames', 's', (0.05, 10.0)),
    Param('ransac', False, '1-point RANSAC on the matches (both models)'),
    Param('ransac_threshold_px', 1.5, '1-point RANSAC low-innovation inlier threshold', 'px',
          (0.1, 50.0)),
    Param('coarse_to_fine', False, 'half-resolution search first when the search box is large '
          '(both models)'),
    Param('pyramid_min_half', 16.0, 'search boxes larger than this go coarse-to-fine', 'px',
          (2.0, 1000.0)),
)
GYRO_FIELDS = {p.name: p.name for p in GYRO}
GYRO_FIELDS.update(gyro_bias_walk='bias_walk', gyro_init_bias_std='init_bias_std',
                   gyro_scale_noise='scale_noise')

VSLAM_NODE = FILTER + NODE + GYRO

CAMERA_NODE = (
    Param('source', '0', 'device index or path, video file, or image folder'),
    Param('calibration_file', '', 'camera_calibration YAML (the ROS camera driver format); '
          'empty = uncalibrated guess (fx = fy = width)'),
    Param('frame_id', 'camera_optical', 'frame_id of image and camera info'),
    Param('rate', 30.0, "frame rate for folders and files; 0 = the file's own rate", 'Hz',
          (0.0, 1000.0)),
    Param('width', 640, 'requested device width', 'px', (1, 10000)),
    Param('height', 480, 'requested device height', 'px', (1, 10000)),
    Param('fps', 30.0, 'requested device frame rate', 'Hz', (1.0, 1000.0)),
    Param('loop', True, 'restart a file or folder at its end (else stop publishing)'),
    Param('retry_period', 1.0, 'time between attempts to reopen a lost device', 's',
          (0.05, 60.0)),
    *PRIORITY,
)

FILTER_DEFAULTS = defaults(FILTER)
GYRO_DEFAULTS = {GYRO_FIELDS[p.name]: p.default for p in GYRO}   # by GyroConfig field
NODE_DEFAULTS = defaults(NODE)


# -- the shipped files, written from the tables ---------------------------------------------
_HEADER = ('{node} parameters: written from quad_vslam/params.py ({table}) by\n'
           'scripts/write_params.py; edit the table, not this file.')
FILES = {'vslam_node': ('config/vslam.yaml', 'VSLAM_NODE', VSLAM_NODE),
         'camera_node': ('config/camera.yaml', 'CAMERA_NODE', CAMERA_NODE)}


def shipped(pkg_dir):
    """config/*.yaml and the README tables of the package at pkg_dir (quad_common.params)."""
    pkg = pathlib.Path(pkg_dir)
    return Shipped(
        tuple((pkg / rel, yaml_text(node, table, _HEADER.format(node=node, table=name)))
              for node, (rel, name, table) in FILES.items()),
        pkg / 'README.md',
        tuple((f'<!-- params:{node} -->\n', f'<!-- /params:{node} -->', markdown(table))
              for node, (_, _, table) in FILES.items()))
