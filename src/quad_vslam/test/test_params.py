"""One parameter table per node: the config files, the README and the filter's defaults agree
with quad_vslam.params (scripts/write_params.py rewrites the files)."""
import dataclasses
import os

import numpy as np
from quad_common.params import shipped_problems, WRITE_COMMAND
from quad_vslam import gyro_slam
from quad_vslam import params
from quad_vslam import slam
import yaml

PKG = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_shipped_config_files_and_readme_tables_are_the_tables():
    shipped = params.shipped(PKG)
    assert shipped_problems(shipped) == [], f'run {WRITE_COMMAND}'
    for node, (rel, _, table) in params.FILES.items():
        with open(os.path.join(PKG, rel)) as f:
            assert yaml.safe_load(f) == {f'/{node}': {'ros__parameters':
                                                      params.defaults(table)}}


def test_filter_defaults_come_from_the_tables():
    cfg = slam.VslamConfig()
    names = [f.name for f in dataclasses.fields(cfg)]
    # every filter parameter is a VslamConfig field with the table's default; the two others
    # are not node parameters (the mount comes from camera_mount_rpy_deg)
    assert set(names) - {p.name for p in params.FILTER} == {'init_pose_var', 'q_body_cam'}
    for p in params.FILTER:
        assert getattr(cfg, p.name) == p.default and type(getattr(cfg, p.name)) is \
            type(p.default), p.name
    g = gyro_slam.GyroConfig()
    for p in params.GYRO:
        assert getattr(g, params.GYRO_FIELDS[p.name]) == p.default, p.name
    # the node's (user-visible) defaults: the thesis filter, no RANSAC, no coarse-to-fine
    assert g.ransac is False and g.coarse_to_fine is False
    assert np.allclose(cfg.q_body_cam, slam.Q_BODY_CAM_FORWARD)


def test_every_node_parameter_once():
    for table in (params.VSLAM_NODE, params.CAMERA_NODE):
        names = [p.name for p in table]
        assert len(names) == len(set(names))
        for p in table:
            assert p.check(p.default) == p.default      # defaults inside their own ranges
