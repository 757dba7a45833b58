"""Inverse-depth features (thesis eq. 4.22–4.34, after Civera, Davison & Montiel).

y_i = [x_i, y_i, z_i, θ_i, φ_i, ρ_i]: camera position when first seen, azimuth, elevation
and inverse depth; the point is r_i + m(θ_i, φ_i)/ρ_i with
m = [cos φ sin θ, −sin φ, cos φ cos θ] (eq. 4.22). A feature whose linearity index is small
can be converted to a Cartesian point p_i (3) to save state size.
"""
import numpy as np

from . import quaternion as quat

ID_DIM = 6
XYZ_DIM = 3


def direction(theta, phi):
    """m(θ, φ) (eq. 4.22)."""
    cp = np.cos(phi)
    return np.array([cp * np.sin(theta), -np.sin(phi), cp * np.cos(theta)])


def direction_jacobian(theta, phi):
    """∂m/∂θ and ∂m/∂φ (3 each)."""
    cp, sp = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    return np.array([cp * ct, 0.0, -cp * st]), np.array([-sp * st, -cp, -sp * ct])


def directions_many(theta, phi):
    """m, ∂m/∂θ, ∂m/∂φ for arrays of angles → three (N×3) arrays."""
    cp, sp = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    m = np.column_stack([cp * st, -sp, cp * ct])
    dth = np.column_stack([cp * ct, np.zeros_like(cp), -cp * st])
    dph = np.column_stack([-sp * st, -cp, -sp * ct])
    return m, dth, dph


def angles_from_ray(n):
    """θ = atan2(n_x, n_z), φ = atan2(−n_y, √(n_x² + n_z²)) (eq. 4.24) and ∂(θ, φ)/∂n (2×3)."""
    nx, ny, nz = n
    s2 = nx * nx + nz * nz
    s = np.sqrt(s2)
    n2 = s2 + ny * ny
    theta = np.arctan2(nx, nz)
    phi = np.arctan2(-ny, s)
    J = np.array([[nz / s2, 0.0, -nx / s2],
                  [nx * ny / (s * n2), -s / n2, nz * ny / (s * n2)]])
    return theta, phi, J


def init_from_ray(r, q, h_c, rho0):
    """Feature y (6) from camera position r, orientation q^WC and camera-frame ray h_c.

    Returns y, ∂y/∂r (6×3), ∂y/∂q (6×4), ∂y/∂h_c (6×3) (eq. 4.25–4.33).
    """
    Rwc = quat.to_rotation(q)
    n = Rwc @ h_c                                    # eq. 4.23
    theta, phi, Ja = angles_from_ray(n)
    y = np.array([r[0], r[1], r[2], theta, phi, rho0])
    dy_dr = np.zeros((6, 3))
    dy_dr[:3] = np.eye(3)
    dy_dq = np.zeros((6, 4))
    dy_dq[3:5] = Ja @ quat.rotate_jacobian(q, h_c)
    dy_dh = np.zeros((6, 3))
    dy_dh[3:5] = Ja @ Rwc
    return y, dy_dr, dy_dq, dy_dh


def augment_covariance(P, J_cam, J_pix, pixel_var, rho_var, cam_dim=13):
    """Grow P by one inverse-depth feature (eq. 4.34).

    J_cam: ∂y/∂x_c (6×cam_dim), J_pix: ∂y/∂pixel (6×2); pixel noise R = pixel_var·I and
    σ_ρ² = rho_var on the inverse depth.
    """
    n = P.shape[0]
    Pn = np.empty((n + ID_DIM, n + ID_DIM))
    Pn[:n, :n] = P
    cross = J_cam @ P[:cam_dim, :]                    # (6×n)
    Pn[n:, :n] = cross
    Pn[:n, n:] = cross.T
    Pyy = cross[:, :cam_dim] @ J_cam.T + pixel_var * (J_pix @ J_pix.T)
    Pyy[5, 5] += rho_var
    Pn[n:, n:] = 0.5 * (Pyy + Pyy.T)
    return Pn


def to_point(y):
    """Cartesian point of an inverse-depth feature and its Jacobian ∂p/∂y (3×6)."""
    m = direction(y[3], y[4])
    dth, dph = direction_jacobian(y[3], y[4])
    rho = y[5]
    J = np.zeros((3, 6))
    J[:, :3] = np.eye(3)
    J[:, 3] = dth / rho
    J[:, 4] = dph / rho
    J[:, 5] = -m / rho ** 2
    return y[:3] + m / rho, J


def linearity_index(y, P_yy, r_cam):
    """Civera's depth linearity index L_d = 4 σ_d / d₁ · |cos α| (small → convert to XYZ)."""
    rho = y[5]
    if rho <= 0:
        return np.inf
    m = direction(y[3], y[4])
    p = y[:3] + m / rho
    hw = p - r_cam
    d1 = np.linalg.norm(hw)
    if d1 < 1e-9:
        return np.inf
    sigma_d = np.sqrt(max(P_yy[5, 5], 0.0)) / rho ** 2
    cos_a = float(np.dot(m, hw)) / d1
    return 4.0 * sigma_d / d1 * abs(cos_a)
