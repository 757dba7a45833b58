"""Camera geometry: rendered marks land where the published K, D say (within 0.5 px)."""
import math

import cv2
import numpy as np
import pytest

from quad_common.rotations import from_euler_rpy, to_rotation
from quad_sim.camera import Camera, CameraParams, R_BC_FORWARD, Room

PX_PER_M = 128.0
BG = 60


def dotted_texture(px_per_m):
    """Uniform texture with small Gaussian dots (sigma 1.6 cm) on a 0.5 m grid.

    Records the dots' world points on the surface (surf.dots).
    """
    sig = 0.0156 * px_per_m
    r = int(4 * sig)
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    blob = 180.0 * np.exp(-(xx ** 2 + yy ** 2) / (2 * sig ** 2))

    def fn(surf, rows, cols):
        img = np.full((rows, cols), BG, np.float32)
        pts = []
        step = int(0.5 * px_per_m)
        s_u, s_v = surf.size[0] / cols, surf.size[1] / rows
        for i in range(step // 2, cols, step):
            for j in range(step // 2, rows, step):
                img[j - r:j + r + 1, i - r:i + r + 1] += blob
                pts.append(surf.origin + (i + 0.5) * s_u * surf.e1 + (j + 0.5) * s_v * surf.e2)
        surf.dots = np.array(pts)
        return np.clip(img, 0, 255).astype(np.uint8)
    return fn


@pytest.fixture(scope='module')
def room():
    return Room(px_per_m=PX_PER_M, texture_fn=dotted_texture(PX_PER_M))


@pytest.fixture(scope='module')
def fine_room():
    """Texels much finer than pixels: the renderer has to pick coarser pyramid levels."""
    return Room(px_per_m=512.0, texture_fn=dotted_texture(512.0))


def centroid(img, u, v, r=5):
    x0, y0 = int(round(u)) - r, int(round(v)) - r
    win = img[y0:y0 + 2 * r + 1, x0:x0 + 2 * r + 1].astype(float) - BG
    win[win < 0] = 0
    yy, xx = np.mgrid[0:2 * r + 1, 0:2 * r + 1]
    return (x0 + (win * xx).sum() / win.sum(), y0 + (win * yy).sum() / win.sum()), win.max()


@pytest.mark.parametrize('dist', [(0, 0, 0, 0, 0), (-0.25, 0.08, 0.001, -0.0005, 0.0)])
@pytest.mark.parametrize('pose', [((0, 0, 1.2), (0, 0, 0)), ((0.5, -0.3, 1.0), (8, -12, 30)),
                                  ((-1.0, 1.0, 1.5), (-15, 10, 200))])
@pytest.mark.parametrize('fine', [False, True])
def test_points_project_where_camera_info_says(room, fine_room, dist, pose, fine):
    if fine:
        room = fine_room
    params = CameraParams(noise_std=0.0, dist=dist, cx=322.3, cy=236.9, fx=505.0, fy=498.0)
    cam = Camera(params, room)
    info = cam.camera_info()
    k = np.array(info['k']).reshape(3, 3)
    d = np.array(info['d'])
    p, rpy = pose
    r_wc, c = cam.camera_pose(p, from_euler_rpy(*(math.radians(a) for a in rpy)))
    img = cam.render([(r_wc, c)])
    pts = np.vstack([s.dots for s in room.surfaces])
    pc = (pts - c) @ r_wc
    uv, _ = cv2.projectPoints(pc.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k, d)
    uv = uv.reshape(-1, 2)
    errs = []
    for (u, v), z in zip(uv, pc[:, 2]):
        if z < 1.0 or not (8 <= u < params.width - 8 and 8 <= v < params.height - 8):
            continue
        (cu, cv_), peak = centroid(img, u, v)
        if peak < 40:     # dot too small at this range to measure
            continue
        errs.append(math.hypot(cu - u, cv_ - v))
    assert len(errs) >= 15
    print(f'dots {len(errs)} max {max(errs):.3f} px mean {np.mean(errs):.3f} px')
    assert max(errs) < 0.5, (max(errs), np.mean(errs))


def test_default_mount_is_forward_looking(room):
    cam = Camera(CameraParams(noise_std=0.0), room)
    r_wc, c = cam.camera_pose((0, 0, 1), (1, 0, 0, 0))
    assert r_wc @ [0, 0, 1] == pytest.approx([1, 0, 0])    # optical z = body forward
    assert r_wc @ [1, 0, 0] == pytest.approx([0, -1, 0])   # optical x = body right
    assert r_wc @ [0, 1, 0] == pytest.approx([0, 0, -1])   # optical y = body down
    assert np.allclose(R_BC_FORWARD @ R_BC_FORWARD.T, np.eye(3))
    # a tilted mount: pitched 30 deg down about body y
    cam2 = Camera(CameraParams(noise_std=0.0, mount_rpy_deg=(0, 30, 0)), room)
    z = cam2.camera_pose((0, 0, 1), (1, 0, 0, 0))[0] @ [0, 0, 1]
    assert z == pytest.approx([math.cos(math.radians(30)), 0, -math.sin(math.radians(30))])


def test_no_gaps_between_surfaces():
    room = Room(px_per_m=32.0, texture_fn=lambda s, r, c: np.full((r, c), 128, np.uint8))
    cam = Camera(CameraParams(noise_std=0.0), room)
    for yaw in np.linspace(0, 2 * math.pi, 24, endpoint=False):
        for roll, pitch in ((0.0, 0.0), (0.35, -0.3), (-0.3, 0.35)):
            q = from_euler_rpy(roll, pitch, yaw)
            img = cam.render([cam.camera_pose((0.7, -0.4, 1.1), q)])
            assert np.all(img == 128)


def test_noise_and_seed():
    room = Room(px_per_m=64.0, seed=2)
    pose = [(to_rotation(from_euler_rpy(0, 0, 0)) @ R_BC_FORWARD, np.array([0, 0, 1.0]))]
    clean = Camera(CameraParams(noise_std=0.0), room).render(pose).astype(float)
    a = Camera(CameraParams(noise_std=3.0), room, seed=7).render(pose).astype(float)
    b = Camera(CameraParams(noise_std=3.0), room, seed=7).render(pose).astype(float)
    assert np.array_equal(a, b)
    resid = (a - clean)[(clean > 20) & (clean < 235)]
    assert resid.std() == pytest.approx(3.0, rel=0.1)
    assert abs(resid.mean()) < 0.1


def test_motion_blur_from_rotation(room):
    cam = Camera(CameraParams(noise_std=0.0, exposure_s=0.01), room)
    still = [cam.camera_pose((0, 0, 1.25), from_euler_rpy(0, 0, 0.0))] * 9
    assert cam.blur_samples(still[0], still[-1]) == 1
    # 3 rad/s yaw during 10 ms: 0.03 rad ~ 15 px of horizontal image motion
    moving = [cam.camera_pose((0, 0, 1.25), from_euler_rpy(0, 0, a))
              for a in np.linspace(-0.015, 0.015, 9)]
    assert cam.blur_samples(moving[0], moving[-1]) == cam.p.blur_max_samples
    pts = np.vstack([s.dots for s in room.surfaces])
    uv, z = cam.project(pts, *still[4])
    near_centre = [(u, v) for (u, v), d in zip(uv, z)
                   if d > 0 and 100 < u < 540 and 100 < v < 380]
    assert near_centre

    def spread(img, u, v):
        x0, y0 = int(round(u)) - 15, int(round(v)) - 15
        win = img[y0:y0 + 31, x0:x0 + 31].astype(float) - BG
        win[win < 0] = 0
        yy, xx = np.mgrid[0:31, 0:31]
        m = win.sum()
        mx, my = (win * xx).sum() / m, (win * yy).sum() / m
        return (math.sqrt((win * (xx - mx) ** 2).sum() / m),
                math.sqrt((win * (yy - my) ** 2).sum() / m), mx + x0, my + y0)

    sharp, blurred = cam.render(still), cam.render(moving)
    for u, v in near_centre[:5]:
        sx0, sy0, ux0, _ = spread(sharp, u, v)
        sx1, sy1, ux1, _ = spread(blurred, u, v)
        assert sx1 > sx0 + 2.5          # smeared along x by ~15 px (std ~4 px)
        assert sy1 == pytest.approx(sy0, abs=0.3)
        assert ux1 == pytest.approx(ux0, abs=0.5)   # centred on the mid-exposure pose
