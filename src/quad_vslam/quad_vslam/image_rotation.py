"""Camera rotation between two frames from whole small blurry images.

Klein & Murray ("Improving the agility of keyframe-based SLAM", ECCV 2008) align heavily
down-sampled, blurred copies of consecutive frames to predict the inter-frame rotation: at
that scale motion blur is no worse than the blur applied on purpose, and a sudden change of
the rotation rate — which a constant-velocity prediction cannot follow — is measured from
the images themselves. Here:

- each frame becomes a small pinhole image: the full image reduced by a Gaussian pyramid,
  resampled once through the lens model onto an undistorted grid (64 px wide by
  default), blurred, and normalised to zero mean and unit variance (auto exposure changes
  the gain and offset of a frame, which this removes);
- the rotation R (current camera in the previous camera frame) minimises
  Σ_u (I_cur(π(Rᵀ K⁻¹ u)) − I_prev(u))² over the previous image's pixels u, by Gauss–Newton
  with the efficient second-order (ESM) Jacobian, coarse-to-fine over two levels, from an
  initial guess (the filter's prediction);
- the result comes with the residual it left and the share of pixels that overlapped, so
  that a frame that does not align (a covered lens, a scene change) gives no measurement.
"""
from dataclasses import dataclass

import cv2
import numpy as np

from . import quaternion as quat


@dataclass
class RotationEstimate:
    R: np.ndarray            # current camera in the previous camera frame (3×3)
    residual: float          # RMS of the normalised intensity difference left [-]
    overlap: float           # share of the previous image's pixels inside the current one [-]
    iterations: int


class ImageRotation:
    """Small-blurry-image rotation between frames of one camera (see the module docstring).

    camera: the quad_vslam.camera_model.CameraModel of the full images; width: the small
    image's width [px] (height in proportion); blur: Gaussian sigma on the small image [px].
    """

    def __init__(self, camera, width=64, blur=0.75):
        self.camera = camera
        self.scale = width / float(camera.width)
        self.w = int(width)
        self.h = max(8, int(round(camera.height * self.scale)))
        self.blur = blur
        # the pyramid level whose size is closest above the small image
        self.levels = 0
        while camera.width / 2 ** (self.levels + 1) >= self.w:
            self.levels += 1
        # a pinhole grid over the same field of view: focal lengths and centre scaled
        s = self.scale
        self.fx, self.fy = camera.fx * s, camera.fy * s
        self.cx, self.cy = (camera.cx + 0.5) * s - 0.5, (camera.cy + 0.5) * s - 0.5
        us, vs = np.meshgrid(np.arange(self.w, dtype=float), np.arange(self.h, dtype=float))
        xn = np.column_stack([((us - self.cx) / self.fx).ravel(),
                              ((vs - self.cy) / self.fy).ravel()])
        uv_full = camera.distort(xn)
        ps = 2.0 ** self.levels
        self.map_x = ((uv_full[:, 0] + 0.5) / ps - 0.5).reshape(self.h, self.w).astype(np.float32)
        self.map_y = ((uv_full[:, 1] + 0.5) / ps - 0.5).reshape(self.h, self.w).astype(np.float32)
        # rays of the small grid (K⁻¹ u), at both levels
        # (pyrDown halves a size rounding up)
        self.rays = [self._rays(self.w, self.h, 1.0),
                     self._rays((self.w + 1) // 2, (self.h + 1) // 2, 0.5)]

    def _rays(self, w, h, s):
        us, vs = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        fx, fy = self.fx * s, self.fy * s
        cx, cy = (self.cx + 0.5) * s - 0.5, (self.cy + 0.5) * s - 0.5
        d = np.column_stack([((us - cx) / fx).ravel(), ((vs - cy) / fy).ravel(),
                             np.ones(us.size)])
        return d, (fx, fy, cx, cy)

    def small(self, image):
        """The small normalised pinhole image (float32, h×w) of a full mono8 frame; None
        when the frame has no texture to align (a covered lens, a uniform wall)."""
        img = image
        for _ in range(self.levels):
            img = cv2.pyrDown(img)
        s = cv2.remap(img, self.map_x, self.map_y, cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE).astype(np.float32)
        if self.blur > 0:
            s = cv2.GaussianBlur(s, (0, 0), self.blur)
        sd = float(s.std())
        if not sd > 2.0:
            return None
        return (s - float(s.mean())) / sd

    def estimate(self, prev, cur, R0=None, iterations=(4, 2), tol=5e-4):
        """RotationEstimate aligning the small image `cur` to `prev` (both from `small`),
        starting from R0 (default identity); None when too little of the images overlap.
        iterations: Gauss–Newton steps at the half and the full small size at most; tol:
        a step below this [rad] ends a level."""
        R = np.eye(3) if R0 is None else np.array(R0, dtype=float)
        pyr = [(prev, cur), (cv2.pyrDown(prev), cv2.pyrDown(cur))]
        total = 0
        res, overlap = np.inf, 0.0
        for level in (1, 0):
            a, b = pyr[level]
            d, (fx, fy, cx, cy) = self.rays[level]
            h, w = a.shape
            ta = a.ravel()
            gax = cv2.Sobel(a, cv2.CV_32F, 1, 0, ksize=1, scale=0.5).ravel()
            gay = cv2.Sobel(a, cv2.CV_32F, 0, 1, ksize=1, scale=0.5).ravel()
            # the current image and its gradients, warped together (one remap)
            b3 = cv2.merge([b, cv2.Sobel(b, cv2.CV_32F, 1, 0, ksize=1, scale=0.5),
                            cv2.Sobel(b, cv2.CV_32F, 0, 1, ksize=1, scale=0.5)])
            for _ in range(iterations[0 if level else 1]):
                total += 1
                p = d @ R                          # Rᵀ d for every row d
                z = p[:, 2]
                if np.min(z) <= 1e-3:
                    return None                    # beyond 90°: nothing to align
                x = p[:, 0] / z
                y = p[:, 1] / z
                u = (fx * x + cx).astype(np.float32)
                v = (fy * y + cy).astype(np.float32)
                ok = (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
                overlap = float(np.count_nonzero(ok)) / ok.size
                if overlap < 0.3:
                    return None
                wb = cv2.remap(b3, u.reshape(h, w), v.reshape(h, w),
                               cv2.INTER_LINEAR).reshape(-1, 3)[ok]
                r = wb[:, 0] - ta[ok]
                # ESM: the mean of the two images' gradients, times the rotation Jacobian of
                # the projection for R ← R exp([δ]×):
                # ∂u/∂δ = fx (xy, −(1 + x²), y), ∂v/∂δ = fy (1 + y², −xy, −x)
                gx = (0.5 * fx) * (wb[:, 1] + gax[ok])
                gy = (0.5 * fy) * (wb[:, 2] + gay[ok])
                x, y = x[ok], y[ok]
                xy = x * y
                J = np.empty((r.size, 3))
                J[:, 0] = gx * xy + gy * (1.0 + y * y)
                J[:, 1] = -gx * (1.0 + x * x) - gy * xy
                J[:, 2] = gx * y - gy * x
                # Huber weights on the normalised residual
                wt = np.minimum(1.0, 0.5 / np.maximum(np.abs(r), 1e-9))
                Jw = J * wt[:, None]
                Hm = Jw.T @ J
                Hm[np.diag_indices(3)] += 1e-6
                step = -np.linalg.solve(Hm, Jw.T @ r)
                R = R @ quat.to_rotation(quat.from_rotvec(step))
                res = float(np.sqrt(np.mean(r * r)))
                if not np.all(np.isfinite(step)):
                    return None
                if np.linalg.norm(step) < tol:
                    break
        return RotationEstimate(R, res, overlap, total)
