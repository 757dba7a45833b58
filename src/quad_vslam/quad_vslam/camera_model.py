"""Pinhole camera with OpenCV/ROS lens distortion (plumb_bob, rational_polynomial).

Camera frame = camera_optical (z forward, x right, y down). Normalised image coordinates
``x_n = (x/z, y/z)``; pixel = ``K · distort(x_n)``. The thesis used an undistorted pinhole
(u0, v0, f_ku, f_kv); real lenses need the distortion, so predictions are distorted and
measured pixels are undistorted for feature initialisation.
"""
from dataclasses import dataclass, field

import numpy as np


@dataclass
class CameraModel:
    width: int                 # image width [px]
    height: int                # image height [px]
    fx: float                  # focal length along x [px]
    fy: float                  # focal length along y [px]
    cx: float                  # principal point x [px]
    cy: float                  # principal point y [px]
    # OpenCV order k1, k2, p1, p2, k3, k4, k5, k6 (missing = 0) [-]
    dist: np.ndarray = field(default_factory=lambda: np.zeros(8))
    # normalised radius beyond which the distortion model is not trusted [-]
    max_radius: float = 0.0

    def __post_init__(self):
        d = np.zeros(8)
        src = np.asarray(self.dist, dtype=float).ravel()[:8]
        d[:len(src)] = src
        self.dist = d
        if self.width <= 0 or self.height <= 0 or self.fx <= 0 or self.fy <= 0:
            raise ValueError('camera model needs positive image size and focal lengths')
        if not np.all(np.isfinite(d)):
            raise ValueError('non-finite distortion coefficients')
        self.distorted = bool(np.any(d != 0.0))
        if self.max_radius <= 0.0:
            # largest undistorted radius over the image border, with a margin
            w, h = self.width, self.height
            t = np.linspace(0.0, 1.0, 33)
            border = np.concatenate([
                np.column_stack([t * (w - 1), np.zeros_like(t)]),
                np.column_stack([t * (w - 1), np.full_like(t, h - 1)]),
                np.column_stack([np.zeros_like(t), t * (h - 1)]),
                np.column_stack([np.full_like(t, w - 1), t * (h - 1)])])
            xn = self.undistort(border)
            self.max_radius = 1.15 * float(np.max(np.linalg.norm(xn, axis=1)))

    @classmethod
    def from_camera_info(cls, width, height, K, D):
        """K: 9 row-major values, D: plumb_bob (5) or rational_polynomial (8) coefficients."""
        K = np.asarray(K, dtype=float).ravel()
        if K.size != 9:
            raise ValueError(f'camera matrix needs 9 values, got {K.size}')
        D = np.asarray(D, dtype=float).ravel()
        if D.size not in (0, 4, 5, 8, 12, 14):
            raise ValueError(f'unsupported number of distortion coefficients: {D.size}')
        if D.size > 8 and np.any(D[8:] != 0):
            raise ValueError('thin-prism / tilted distortion terms are not supported')
        return cls(int(width), int(height), K[0], K[4], K[2], K[5], D[:8])

    # -- distortion ------------------------------------------------------------------------
    def _distort_norm(self, xn):
        """Distorted normalised coordinates and their 2×2 Jacobians, for xn (N×2)."""
        k1, k2, p1, p2, k3, k4, k5, k6 = self.dist
        x, y = xn[:, 0], xn[:, 1]
        r2 = x * x + y * y
        r4 = r2 * r2
        r6 = r4 * r2
        num = 1.0 + k1 * r2 + k2 * r4 + k3 * r6
        den = 1.0 + k4 * r2 + k5 * r4 + k6 * r6
        rad = num / den
        dnum = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4
        dden = k4 + 2.0 * k5 * r2 + 3.0 * k6 * r4
        drad = (dnum * den - num * dden) / (den * den)   # ∂rad/∂r²
        xd = np.empty_like(xn)
        xd[:, 0] = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        xd[:, 1] = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        J = np.empty((xn.shape[0], 2, 2))
        J[:, 0, 0] = rad + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x
        J[:, 0, 1] = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
        J[:, 1, 0] = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
        J[:, 1, 1] = rad + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x
        return xd, J

    def distort(self, xn, jacobian=False):
        """Normalised undistorted (N×2) → pixels (N×2); optionally ∂pixel/∂xn (N×2×2)."""
        xn = np.atleast_2d(np.asarray(xn, dtype=float))
        if self.distorted:
            xd, J = self._distort_norm(xn)
        else:
            xd = xn
            J = np.broadcast_to(np.eye(2), (xn.shape[0], 2, 2)).copy() if jacobian else None
        uv = np.empty_like(xd)
        uv[:, 0] = self.fx * xd[:, 0] + self.cx
        uv[:, 1] = self.fy * xd[:, 1] + self.cy
        if not jacobian:
            return uv
        J = J.copy()
        J[:, 0, :] *= self.fx
        J[:, 1, :] *= self.fy
        return uv, J

    def undistort(self, uv, jacobian=False, iterations=30):
        """Pixels (N×2) → normalised undistorted coordinates (Newton iterations).

        With ``jacobian``: also ∂xn/∂pixel (N×2×2), the inverse of the distortion Jacobian.
        """
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        xd = np.empty_like(uv)
        xd[:, 0] = (uv[:, 0] - self.cx) / self.fx
        xd[:, 1] = (uv[:, 1] - self.cy) / self.fy
        if not self.distorted:
            xn = xd
            if jacobian:
                J = np.zeros((uv.shape[0], 2, 2))
                J[:, 0, 0] = 1.0 / self.fx
                J[:, 1, 1] = 1.0 / self.fy
                return xn, J
            return xn
        xn = xd.copy()
        for _ in range(iterations):
            f, J = self._distort_norm(xn)
            r = f - xd
            det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
            det = np.where(np.abs(det) < 1e-12, 1e-12, det)
            dx = (J[:, 1, 1] * r[:, 0] - J[:, 0, 1] * r[:, 1]) / det
            dy = (-J[:, 1, 0] * r[:, 0] + J[:, 0, 0] * r[:, 1]) / det
            xn[:, 0] -= dx
            xn[:, 1] -= dy
            if not np.any(np.abs(r) >= 1e-12):
                break
        if not jacobian:
            return xn
        _, J = self._distort_norm(xn)
        J[:, 0, :] *= self.fx
        J[:, 1, :] *= self.fy
        return xn, np.linalg.inv(J)

    # -- projection ------------------------------------------------------------------------
    def project(self, pc, jacobian=False):
        """Points in the camera frame (N×3) → pixels (N×2), valid mask, ∂pixel/∂pc (N×2×3).

        A point is valid when it is in front of the camera, inside the trusted distortion
        radius and inside the image.
        """
        pc = np.atleast_2d(np.asarray(pc, dtype=float))
        z = pc[:, 2]
        zs = np.where(z > 1e-9, z, 1e-9)
        xn = pc[:, :2] / zs[:, None]
        valid = (z > 1e-6) & (np.linalg.norm(xn, axis=1) < self.max_radius)
        if jacobian:
            uv, Jd = self.distort(xn, jacobian=True)
        else:
            uv = self.distort(xn)
        valid &= ((uv[:, 0] >= 0) & (uv[:, 0] <= self.width - 1)
                  & (uv[:, 1] >= 0) & (uv[:, 1] <= self.height - 1))
        if not jacobian:
            return uv, valid
        Jp = np.zeros((pc.shape[0], 2, 3))   # ∂xn/∂pc
        Jp[:, 0, 0] = 1.0 / zs
        Jp[:, 1, 1] = 1.0 / zs
        Jp[:, 0, 2] = -pc[:, 0] / (zs * zs)
        Jp[:, 1, 2] = -pc[:, 1] / (zs * zs)
        return uv, valid, Jd @ Jp

    def ray(self, uv, jacobian=False):
        """Pixels (N×2) → rays [x_n, y_n, 1] (N×3); optionally ∂ray/∂pixel (N×3×2)."""
        if jacobian:
            xn, J = self.undistort(uv, jacobian=True)
        else:
            xn = self.undistort(uv)
        h = np.column_stack([xn, np.ones(xn.shape[0])])
        if not jacobian:
            return h
        Jr = np.zeros((xn.shape[0], 3, 2))
        Jr[:, :2, :] = J
        return h, Jr
