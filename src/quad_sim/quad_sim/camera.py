"""Pinhole camera rendering a textured box room (walls, floor, ceiling), mono8.

Rendering: every room surface is a plane, so its image is a homography of its texture,
    H = K [s R_cw e1, s R_cw e2, R_cw (O - C)]        (texel (i, j) at O + s (i e1 + j e2))
Each surface polygon is clipped against the near plane, projected, and its texture (the level
of an area-averaged pyramid whose texels are still >= 1 px where the surface is nearest) warped
with cv2.warpPerspective into the polygon's bounding box and composited through a convex-polygon
mask. Seen from inside a convex room the visible polygons tile the image, so no depth test is
needed. Lens distortion (plumb_bob k1 k2 p1 p2 k3) is applied afterwards with a precomputed
cv2.remap from an ideal image rendered with a margin. Motion blur averages sub-frames over the
exposure (only as many as the image motion needs; see `render`). Pixel noise is Gaussian, drawn
from a seeded bank of noise frames at random offsets.

The camera optical frame is z forward, x right, y down; its mounting on the body is R_bc
(camera axes in body axes) and t_bc [m]. The default, like the thesis's forward-looking
Firefly MV: optical z = body +x, optical x = body -y, optical y = body -z.
"""
from dataclasses import dataclass, field
import functools
import math

import cv2
import numpy as np
from quad_common.rotations import euler_to_rotation, to_rotation

R_BC_FORWARD = np.array([[0.0, 0.0, 1.0],
                         [-1.0, 0.0, 0.0],
                         [0.0, -1.0, 0.0]])


@dataclass
class CameraParams:
    width: int = 640                     # image width [px]
    height: int = 480                    # image height [px]
    fx: float = 500.0                    # focal length [px]
    fy: float = 500.0                    # [px]
    cx: float = 319.5                    # principal point [px] (pixel centres at integers)
    cy: float = 239.5                    # [px]
    dist: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)   # plumb_bob k1 k2 p1 p2 k3 [-]
    rate_hz: float = 60.0                # frame rate [Hz]
    exposure_s: float = 0.008            # exposure time [s] (motion blur window)
    noise_std: float = 2.0               # pixel noise std [grey levels]
    blur_max_samples: int = 5            # max sub-frames for motion blur [count]
    blur_px_per_sample: float = 1.0      # image motion per extra sub-frame [px]
    mount_rpy_deg: tuple = (0.0, 0.0, 0.0)  # extra mount rotation about body x y z [deg]
    mount_xyz: tuple = (0.0, 0.0, 0.0)   # camera centre in body axes [m]
    near: float = 0.02                   # near clipping distance [m]

    @property
    def K(self):
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def R_bc(self):
        r, p, y = (math.radians(a) for a in self.mount_rpy_deg)
        return euler_to_rotation(r, p, y) @ R_BC_FORWARD

    @property
    def distorted(self):
        return any(abs(float(k)) > 0.0 for k in self.dist)


@dataclass
class Surface:
    name: str
    origin: np.ndarray       # world point of texel (0, 0) corner [m]
    e1: np.ndarray           # unit vector along texture columns (u) [-]
    e2: np.ndarray           # unit vector along texture rows (v) [-]
    size: tuple              # extent along e1, e2 [m]
    texture: np.ndarray = field(repr=False, default=None)  # uint8 rows x cols
    levels: list = field(repr=False, default=None)          # texture pyramid, level 0 first

    def corners(self):
        o, a, b = self.origin, self.e1 * self.size[0], self.e2 * self.size[1]
        return np.array([o, o + a, o + a + b, o + b])


def procedural_texture(rows, cols, seed, px_per_m):
    """Rich, non-repetitive grey texture: multi-octave value noise plus random shapes."""
    rng = np.random.default_rng(seed)
    img = np.zeros((rows, cols), np.float32)
    for cell, amp in ((3, 0.35), (8, 0.6), (20, 0.8), (60, 1.0), (180, 1.0)):
        g = rng.random((rows // cell + 3, cols // cell + 3)).astype(np.float32)
        up = cv2.resize(g, ((cols // cell + 3) * cell, (rows // cell + 3) * cell),
                        interpolation=cv2.INTER_CUBIC)
        img += amp * up[cell:cell + rows, cell:cell + cols]
    img = (img - img.min()) / max(1e-6, float(img.max() - img.min()))
    img = (40.0 + 170.0 * img).astype(np.uint8)
    area = rows * cols / (px_per_m * px_per_m)
    n_shapes = int(30 * area)
    for _ in range(n_shapes):
        kind = rng.integers(0, 4)
        colour = int(rng.integers(0, 256))
        size = float(np.exp(rng.uniform(np.log(0.03), np.log(0.5)))) * px_per_m
        cx, cy = rng.uniform(0, cols), rng.uniform(0, rows)
        if kind == 0:
            ang = rng.uniform(0, 180)
            box = cv2.boxPoints(((cx, cy), (size, size * rng.uniform(0.2, 1.0)), ang))
            cv2.fillConvexPoly(img, np.round(box * 16).astype(np.int32), colour,
                               cv2.LINE_AA, 4)
        elif kind == 1:
            cv2.circle(img, (int(cx * 16), int(cy * 16)), int(size * 8), colour, -1,
                       cv2.LINE_AA, 4)
        elif kind == 2:
            ang = rng.uniform(0, 2 * np.pi)
            p2 = (cx + size * 1.5 * np.cos(ang), cy + size * 1.5 * np.sin(ang))
            cv2.line(img, (int(cx * 16), int(cy * 16)), (int(p2[0] * 16), int(p2[1] * 16)),
                     colour, max(1, int(size * 0.08)), cv2.LINE_AA, 4)
        else:
            axes = (int(size * 8), int(size * 8 * rng.uniform(0.3, 1.0)))
            cv2.ellipse(img, (int(cx * 16), int(cy * 16)), axes, rng.uniform(0, 180), 0, 360,
                        colour, max(1, int(size * 0.06)), cv2.LINE_AA, 4)
    return cv2.GaussianBlur(img, (0, 0), 0.7)


@functools.lru_cache(maxsize=8)
def _cached_textures(dims, seed, px_per_m):
    return tuple(procedural_texture(r, c, seed * 101 + i, px_per_m)
                 for i, (r, c) in enumerate(dims))


class Room:
    """Axis-aligned box room [m]; textures generated once from `seed` and cached."""

    def __init__(self, bounds=(-4.0, 4.0, -3.0, 3.0, 0.0, 3.0), seed=1, px_per_m=256.0,
                 texture_fn=None):
        x0, x1, y0, y1, z0, z1 = (float(b) for b in bounds)
        if not (x0 < x1 and y0 < y1 and z0 < z1):
            raise ValueError(f'bad room bounds {bounds}')
        self.bounds = (x0, x1, y0, y1, z0, z1)
        self.px_per_m = float(px_per_m)
        ex, ey, ez = np.eye(3)
        lx, ly, lz = x1 - x0, y1 - y0, z1 - z0
        self.surfaces = [
            Surface('floor', np.array([x0, y0, z0]), ex, ey, (lx, ly)),
            Surface('ceiling', np.array([x0, y0, z1]), ex, ey, (lx, ly)),
            Surface('wall_x_max', np.array([x1, y0, z1]), ey, -ez, (ly, lz)),
            Surface('wall_x_min', np.array([x0, y1, z1]), -ey, -ez, (ly, lz)),
            Surface('wall_y_max', np.array([x1, y1, z1]), -ex, -ez, (lx, lz)),
            Surface('wall_y_min', np.array([x0, y0, z1]), ex, -ez, (lx, lz)),
        ]
        dims = tuple((int(round(s.size[1] * px_per_m)), int(round(s.size[0] * px_per_m)))
                     for s in self.surfaces)
        if texture_fn is None:
            texs = _cached_textures(dims, int(seed), self.px_per_m)
        else:
            texs = [texture_fn(s, r, c) for s, (r, c) in zip(self.surfaces, dims)]
        for s, t in zip(self.surfaces, texs):
            s.texture = t
            s.levels = [t]      # INTER_AREA pyramid: texel centres stay at (i + 0.5) s
            while min(s.levels[-1].shape) >= 64 and len(s.levels) < 4:
                prev = s.levels[-1]
                s.levels.append(cv2.resize(prev, (prev.shape[1] // 2, prev.shape[0] // 2),
                                           interpolation=cv2.INTER_AREA))

    def contains(self, p, margin=0.0):
        x0, x1, y0, y1, z0, z1 = self.bounds
        return (x0 + margin < p[0] < x1 - margin and y0 + margin < p[1] < y1 - margin
                and z0 + margin < p[2] < z1 - margin)


def _clip_near(pts, near):
    """Sutherland-Hodgman clip of a polygon (N x 3, camera frame) against z >= near."""
    out = []
    n = len(pts)
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out) if out else np.zeros((0, 3))


class Camera:
    """Renders the room for a camera pose; publishes what CameraParams describe."""

    def __init__(self, params, room, seed=0):
        self.p = params
        self.room = room
        self.rng = np.random.default_rng(seed)
        self.R_bc = params.R_bc
        self.t_bc = np.asarray(params.mount_xyz, float)
        w, h = params.width, params.height
        self._K = params.K
        self._margin = (0, 0)
        self._maps = None
        if params.distorted:
            self._build_distortion_maps()
        mx, my = self._margin
        self._Kr = self._K.copy()
        self._Kr[0, 2] += mx
        self._Kr[1, 2] += my
        self._render_size = (w + 2 * mx, h + 2 * my)
        self._noise = None
        if params.noise_std > 0:
            bank = self.rng.normal(0.0, params.noise_std, (4, h + 32, w + 32))
            bank = np.clip(np.round(bank), -255, 255)
            self._noise_pos = np.clip(bank, 0, 255).astype(np.uint8)
            self._noise_neg = np.clip(-bank, 0, 255).astype(np.uint8)
            self._noise = True

    # -- geometry -----------------------------------------------------------------------------
    def camera_pose(self, p_body, q_body):
        """(R_wc camera -> world, camera centre C [m]) from the body pose."""
        r_wb = to_rotation(q_body)
        return r_wb @ self.R_bc, np.asarray(p_body, float) + r_wb @ self.t_bc

    def project(self, pts_world, r_wc, c):
        """Pixel coordinates (N x 2) of world points with the published K, D (and depth)."""
        pc = (np.asarray(pts_world, float) - c) @ r_wc
        rvec = np.zeros(3)
        uv, _ = cv2.projectPoints(pc.reshape(-1, 1, 3), rvec, np.zeros(3), self._K,
                                  np.asarray(self.p.dist, float))
        return uv.reshape(-1, 2), pc[:, 2]

    def camera_info(self):
        """dict with the CameraInfo fields that describe what `render` produces."""
        k = self._K
        pm = np.hstack([k, np.zeros((3, 1))])
        return {'width': self.p.width, 'height': self.p.height,
                'distortion_model': 'plumb_bob', 'd': [float(x) for x in self.p.dist],
                'k': k.flatten().tolist(), 'r': np.eye(3).flatten().tolist(),
                'p': pm.flatten().tolist()}

    def _build_distortion_maps(self):
        w, h = self.p.width, self.p.height
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        pts = np.stack([uu.ravel(), vv.ravel()], axis=1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)
        und = cv2.undistortPoints(pts, self._K, np.asarray(self.p.dist, float), None, None,
                                  None, crit).reshape(-1, 2)
        mx_ = und[:, 0] * self.p.fx + self.p.cx
        my_ = und[:, 1] * self.p.fy + self.p.cy
        mx = int(math.ceil(max(0.0, -mx_.min(), mx_.max() - (w - 1)))) + 2
        my = int(math.ceil(max(0.0, -my_.min(), my_.max() - (h - 1)))) + 2
        self._margin = (mx, my)
        m1 = (mx_ + mx).reshape(h, w).astype(np.float32)
        m2 = (my_ + my).reshape(h, w).astype(np.float32)
        self._maps = cv2.convertMaps(m1, m2, cv2.CV_16SC2)

    # -- rendering ----------------------------------------------------------------------------
    def _render_ideal(self, r_wc, c):
        w, h = self._render_size
        out = np.zeros((h, w), np.uint8)
        r_cw = r_wc.T
        k = self._Kr
        s = 1.0 / self.room.px_per_m     # level-0 texel size [m]
        near = self.p.near
        for surf in self.room.surfaces:
            pc = (surf.corners() - c) @ r_wc
            if np.all(pc[:, 2] < near):
                continue
            poly = _clip_near(pc, near)
            if len(poly) < 3:
                continue
            uv = (poly[:, :2] / poly[:, 2:3]) * (k[0, 0], k[1, 1]) + (k[0, 2], k[1, 2])
            x0 = max(0, int(math.floor(uv[:, 0].min())))
            y0 = max(0, int(math.floor(uv[:, 1].min())))
            x1 = min(w, int(math.ceil(uv[:, 0].max())) + 1)
            y1 = min(h, int(math.ceil(uv[:, 1].max())) + 1)
            if x1 <= x0 or y1 <= y0:
                continue
            # mip level: the coarsest whose texels are still <= 1 px where the visible part of
            # the surface is nearest. Depth along a pixel ray is z = (n.O)/(n.d), extreme at the
            # corners of the visible region; the ROI corners and the in-image polygon vertices
            # bound it conservatively (any doubtful point counts as near).
            n_c = r_cw @ np.cross(surf.e1, surf.e2)
            n_o = float(n_c @ (r_cw @ (surf.origin - c)))
            inside = (uv[:, 0] >= x0) & (uv[:, 0] <= x1) & (uv[:, 1] >= y0) & (uv[:, 1] <= y1)
            zmin = float(poly[inside, 2].min()) if inside.any() else math.inf
            for u_, v_ in ((x0, y0), (x1, y0), (x0, y1), (x1, y1)):
                den = (n_c[0] * (u_ - k[0, 2]) / k[0, 0] + n_c[1] * (v_ - k[1, 2]) / k[1, 1]
                       + n_c[2])
                z_ = n_o / den if den != 0.0 else -1.0
                zmin = min(zmin, z_ if z_ > 0.0 else near)
            px_per_texel = k[0, 0] * s / max(zmin, near)
            level = 0
            while level + 1 < len(surf.levels) and px_per_texel * 2 ** (level + 1) <= 1.0:
                level += 1
            tex = surf.levels[level]
            a = r_cw @ surf.e1 * (surf.size[0] / tex.shape[1])
            b = r_cw @ surf.e2 * (surf.size[1] / tex.shape[0])
            t = r_cw @ (surf.origin - c) + 0.5 * (a + b)
            hom = k @ np.column_stack([a, b, t])
            hom = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]]) @ hom
            roi_w, roi_h = x1 - x0, y1 - y0
            warped = cv2.warpPerspective(tex, hom, (roi_w, roi_h),
                                         flags=cv2.INTER_LINEAR,
                                         borderMode=cv2.BORDER_REPLICATE)
            mask = np.zeros((roi_h, roi_w), np.uint8)
            pts = np.round((uv - (x0, y0)) * 16.0).astype(np.int32)
            cv2.fillConvexPoly(mask, pts, 255, cv2.LINE_8, 4)
            roi = out[y0:y1, x0:x1]
            cv2.copyTo(warped, mask, roi)
        return out

    def render_pose(self, r_wc, c):
        """Noise-free, blur-free image for one camera pose (distortion applied)."""
        img = self._render_ideal(r_wc, c)
        if self._maps is not None:
            img = cv2.remap(img, self._maps[0], self._maps[1], cv2.INTER_LINEAR)
        return img

    def blur_samples(self, pose_a, pose_b):
        """Sub-frames needed for the image motion between exposure start and end poses."""
        if self.p.blur_max_samples <= 1:
            return 1
        w, h = self.p.width, self.p.height
        k_inv = np.linalg.inv(self._K)
        pix = np.array([[0, 0, 1], [w, 0, 1], [0, h, 1], [w, h, 1], [w / 2, h / 2, 1]], float)
        rays = (k_inv @ pix.T).T * 2.0                     # points 2 m in front
        world = rays @ pose_a[0].T + pose_a[1]
        uv, z = self.project(world, *pose_b)
        ref = pix[:, :2] if self._maps is None else self.project(world, *pose_a)[0]
        disp = float(np.max(np.linalg.norm(uv - ref, axis=1)))
        n = 1 + int(disp / self.p.blur_px_per_sample)
        return max(1, min(self.p.blur_max_samples, n))

    def render(self, poses):
        """Final mono8 frame from the camera poses spanning the exposure (>= 1, in order).

        Motion blur: the frame is rendered once at the mid-exposure pose and the sub-frames
        are that image re-projected through the rotation homographies
        H_i = K R_ci^T R_cmid K^-1 (exact for rotation about the camera centre; the camera's
        translation during the exposure, millimetres on the rigs, is neglected), then averaged.
        """
        mid = poses[len(poses) // 2]
        n = self.blur_samples(poses[0], poses[-1]) if len(poses) > 1 else 1
        img = self._render_ideal(*mid)
        if n > 1:
            k, k_inv = self._Kr, np.linalg.inv(self._Kr)
            acc = np.zeros(img.shape, np.uint16)
            for i in np.round(np.linspace(0, len(poses) - 1, n)).astype(int):
                if poses[i] is mid:
                    acc += img
                    continue
                hom = k @ poses[i][0].T @ mid[0] @ k_inv
                acc += cv2.warpPerspective(img, hom, self._render_size, flags=cv2.INTER_LINEAR,
                                           borderMode=cv2.BORDER_REPLICATE)
            img = ((acc + n // 2) // n).astype(np.uint8)
        if self._maps is not None:
            img = cv2.remap(img, self._maps[0], self._maps[1], cv2.INTER_LINEAR)
        if self._noise:
            k = int(self.rng.integers(0, 4))
            dy, dx = (int(v) for v in self.rng.integers(0, 32, 2))
            h, w = self.p.height, self.p.width
            img = cv2.add(img, self._noise_pos[k, dy:dy + h, dx:dx + w])
            img = cv2.subtract(img, self._noise_neg[k, dy:dy + h, dx:dx + w])
        return img
