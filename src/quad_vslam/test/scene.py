"""A small ray-casting renderer of a textured box room, for tests and benchmarks.

Each pixel's ray (through the camera model, distortion included) is intersected with the
axis-aligned box |x| ≤ hx, |y| ≤ hy, |z| ≤ hz around the origin; the wall's texture is
sampled with cv2.remap. World = map (ENU), body = FLU, camera = camera_optical.
"""
import cv2
import numpy as np

from quad_vslam import quaternion as quat
from quad_vslam.slam import R_BODY_CAM_FORWARD


def texture(size, seed):
    rng = np.random.default_rng(seed)
    img = np.zeros((size, size), np.float32)
    for cell, amp in ((4, 0.3), (12, 0.6), (40, 1.0), (120, 1.0)):
        n = size // cell + 3
        g = cv2.resize(rng.random((n, n)).astype(np.float32), (n * cell, n * cell),
                       interpolation=cv2.INTER_CUBIC)
        img += amp * g[cell:cell + size, cell:cell + size]
    img = (img - img.min()) / (img.max() - img.min())
    img = (40 + 170 * img).astype(np.uint8)
    for _ in range(int(size * size / 3000)):
        c = (int(rng.integers(0, size)), int(rng.integers(0, size)))
        s = int(rng.integers(4, 30))
        col = int(rng.integers(0, 256))
        if rng.random() < 0.5:
            cv2.rectangle(img, c, (c[0] + s, c[1] + int(s * rng.uniform(0.3, 1.5))), col, -1)
        else:
            cv2.circle(img, c, s // 2, col, -1)
    return cv2.GaussianBlur(img, (0, 0), 1.0)


class BoxScene:
    def __init__(self, camera, half=(3.0, 2.5, 1.5), tex_size=1024, seed=3):
        self.cam = camera
        self.half = np.asarray(half, float)
        self.S = tex_size
        self.atlas = np.vstack([texture(tex_size, seed * 10 + k) for k in range(6)])
        us, vs = np.meshgrid(np.arange(camera.width, dtype=float),
                             np.arange(camera.height, dtype=float))
        pix = np.column_stack([us.ravel(), vs.ravel()])
        self.rays = camera.ray(pix)                       # camera frame (N×3)
        self.rng = np.random.default_rng(seed)

    def render(self, R_wc, C, noise_std=0.0):
        d = self.rays @ R_wc.T                            # world-frame directions
        h = self.half
        with np.errstate(divide='ignore', invalid='ignore'):
            t = (np.sign(d) * h - C) / d                  # distance to each slab wall
        t = np.where(np.isfinite(t) & (t > 0), t, np.inf)
        axis = np.argmin(t, axis=1)
        tt = t[np.arange(len(t)), axis]
        p = C + d * tt[:, None]
        pos = np.take_along_axis(d, axis[:, None], 1)[:, 0] > 0
        face = axis * 2 + pos.astype(int)
        # texture coordinates from the two other axes
        a1 = np.where(axis == 0, 1, 0)
        a2 = np.where(axis == 2, 1, 2)
        n = len(p)
        u = (p[np.arange(n), a1] / (2 * h[a1]) + 0.5) * (self.S - 1)
        v = (p[np.arange(n), a2] / (2 * h[a2]) + 0.5) * (self.S - 1) + face * self.S
        H, W = self.cam.height, self.cam.width
        img = cv2.remap(self.atlas, u.reshape(H, W).astype(np.float32),
                        v.reshape(H, W).astype(np.float32), cv2.INTER_LINEAR)
        if noise_std > 0:
            img = np.clip(img + self.rng.normal(0, noise_std, img.shape), 0, 255)
            img = img.astype(np.uint8)
        return img


def gimbal_attitude(t, roll_deg=15.0, pitch_deg=12.0, yaw_deg=30.0, period=6.0):
    """Body attitude (w-first) of a hand-moved gimbal: roll/pitch sinusoids, yaw sweep."""
    w = 2 * np.pi / period
    roll = np.radians(roll_deg) * np.sin(w * t)
    pitch = np.radians(pitch_deg) * np.sin(1.3 * w * t + 0.5)
    yaw = np.radians(yaw_deg) * np.sin(0.5 * w * t)
    return quat.from_euler_rpy(roll, pitch, yaw)


def camera_pose(q_map_body, lever=(0.05, 0.0, 0.03)):
    """Camera rotation (camera → map) and centre for a body pivoting about the origin."""
    R_wb = quat.to_rotation(q_map_body)
    return R_wb @ R_BODY_CAM_FORWARD, R_wb @ np.asarray(lever, float)
