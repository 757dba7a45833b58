"""Feature measurement model (thesis eq. 4.35–4.40) with analytic Jacobians.

Inverse-depth feature: h_C = R^CW((r_i − r^WC) ρ_i + m(θ_i, φ_i))   (directional vector in
the camera frame; eq. 4.35), Cartesian feature: h_C = R^CW(p_i − r^WC). The pixel is the
(distorted) pinhole projection of h_C (eq. 4.36). H = ∂pixel/∂x is assembled from
∂pixel/∂h_C (camera model) and ∂h_C/∂(r, q, y_i) below (eq. 4.37–4.40).
"""
from dataclasses import dataclass

import numpy as np

from . import features as feat
from . import quaternion as quat


@dataclass
class Prediction:
    uv: np.ndarray       # predicted pixels (K×2) [px]
    valid: np.ndarray    # in front of the camera and inside the image (K,) [bool]
    hc: np.ndarray       # h_C (K×3) [filter units / inverse depth scaled]
    H_cam: np.ndarray    # ∂pixel/∂x_c (K×2×13), only r and q columns non-zero
    H_feat: np.ndarray   # ∂pixel/∂y_i (K×2×d), d = 6 (inverse depth) or 3 (Cartesian)


def hc_inverse_depth(r, q, Y):
    """h_C for inverse-depth features Y (N×6) and ∂h_C/∂r, ∂h_C/∂q, ∂h_C/∂y (eq. 4.35, 4.38)."""
    Rcw = quat.to_rotation(q).T
    m, dth, dph = feat.directions_many(Y[:, 3], Y[:, 4])
    rho = Y[:, 5]
    d = Y[:, :3] - r                                      # r_i − r^WC
    v = d * rho[:, None] + m                              # world-frame direction
    hc = v @ Rcw.T
    n = Y.shape[0]
    dh_dr = -rho[:, None, None] * Rcw[None]
    # ∂(R(q)ᵀ v)/∂q = ∂(R(q*) v)/∂q* · ∂q*/∂q
    dh_dq = quat.rotate_jacobian_many(quat.conj(q), v) * quat.CONJ_JACOBIAN.diagonal()
    dh_dy = np.empty((n, 3, 6))
    dh_dy[:, :, :3] = rho[:, None, None] * Rcw[None]
    dh_dy[:, :, 3] = dth @ Rcw.T
    dh_dy[:, :, 4] = dph @ Rcw.T
    dh_dy[:, :, 5] = d @ Rcw.T
    return hc, dh_dr, dh_dq, dh_dy


def hc_cartesian(r, q, X):
    """h_C for Cartesian features X (M×3) and its Jacobians."""
    Rcw = quat.to_rotation(q).T
    v = X - r
    hc = v @ Rcw.T
    m = X.shape[0]
    dh_dr = np.broadcast_to(-Rcw, (m, 3, 3))
    dh_dq = quat.rotate_jacobian_many(quat.conj(q), v) * quat.CONJ_JACOBIAN.diagonal()
    dh_dy = np.broadcast_to(Rcw, (m, 3, 3))
    return hc, dh_dr, dh_dq, dh_dy


def predict(camera, r, q, Y, cartesian=False):
    """Predicted pixels and H blocks for a set of features of one kind."""
    if cartesian:
        hc, dh_dr, dh_dq, dh_dy = hc_cartesian(r, q, Y)
    else:
        hc, dh_dr, dh_dq, dh_dy = hc_inverse_depth(r, q, Y)
    uv, valid, Jp = camera.project(hc, jacobian=True)    # eq. 4.36–4.37
    n = hc.shape[0]
    H_cam = np.zeros((n, 2, 13))
    H_cam[:, :, 0:3] = Jp @ dh_dr
    H_cam[:, :, 3:7] = Jp @ dh_dq
    H_feat = Jp @ dh_dy
    return Prediction(uv, valid, hc, H_cam, H_feat)
