"""Constant-velocity camera motion model (thesis eq. 4.10–4.16).

Camera state x_c (13) = [r^W (3), q^WC (4, w-first), v^W (3), ω^C (3)]. Accelerations are
noise: V = aΔt, Ω = αΔt, n = [V, Ω]:

    r' = r + (v + V)Δt,  q' = q ⊗ q((ω + Ω)Δt),  v' = v + V,  ω' = ω + Ω      (4.10)

F = ∂f/∂x_c (13×13), G = ∂f/∂n (13×6), Q = G P_n Gᵀ with P_n = diag(σ_a²Δt² I, σ_α²Δt² I).
Features do not move, so only the camera block and the camera–feature cross blocks of P
change in the prediction: P_cc' = F P_cc Fᵀ + Q, P_cf' = F P_cf.
"""
import numpy as np

from . import quaternion as quat

R_SL = slice(0, 3)
Q_SL = slice(3, 7)
V_SL = slice(7, 10)
W_SL = slice(10, 13)
MOTION_SL = slice(7, 13)    # v and ω (the gyro model: v and the gyro bias, gyro_motion.B_SL)
CAM_DIM = 13


def predict_state(xc, dt):
    """f(x_c, n = 0): the predicted 13-vector (eq. 4.10)."""
    out = np.empty(CAM_DIM)
    out[R_SL] = xc[R_SL] + xc[V_SL] * dt
    out[Q_SL] = quat.mul(xc[Q_SL], quat.from_rotvec(xc[W_SL] * dt))
    out[V_SL] = xc[V_SL]
    out[W_SL] = xc[W_SL]
    return out


def predict_with_noise(xc, n, dt):
    """f(x_c, n) for a noise sample n = [V, Ω] (used by the finite-difference tests)."""
    x = np.array(xc, dtype=float)
    x[V_SL] = x[V_SL] + n[:3]
    x[W_SL] = x[W_SL] + n[3:]
    return predict_state(x, dt)


def jacobians(xc, dt):
    """F = ∂f/∂x_c (13×13) and G = ∂f/∂n (13×6), eq. 4.11–4.16."""
    q = xc[Q_SL]
    w = xc[W_SL]
    qw = quat.from_rotvec(w * dt)
    dq_dw = quat.left_matrix(q) @ quat.from_omega_dt_jacobian(w, dt)   # eq. 4.14–4.16
    F = np.eye(CAM_DIM)
    F[R_SL, V_SL] = dt * np.eye(3)
    F[Q_SL, Q_SL] = quat.right_matrix(qw)                              # eq. 4.13
    F[Q_SL, W_SL] = dq_dw
    G = np.zeros((CAM_DIM, 6))
    G[R_SL, 0:3] = dt * np.eye(3)
    G[Q_SL, 3:6] = dq_dw
    G[V_SL, 0:3] = np.eye(3)
    G[W_SL, 3:6] = np.eye(3)
    return F, G


def process_noise(G, dt, sigma_a, sigma_alpha, dt_ref=0.0):
    """Q = G P_n Gᵀ (eq. 4.12), σ_a [units/s²], σ_α [rad/s²].

    dt_ref = 0: the thesis's P_n = diag(σ_a²Δt², σ_α²Δt²) (one acceleration impulse per
    frame, so the noise per second shrinks as the frame rate rises). dt_ref > 0: the same
    value at Δt = dt_ref, scaled like continuous white acceleration noise
    (P_n ∝ Δt · dt_ref), so that the filter behaves alike at any frame rate.
    """
    k = dt * dt_ref if dt_ref > 0.0 else dt * dt
    pn = np.concatenate([np.full(3, sigma_a ** 2 * k), np.full(3, sigma_alpha ** 2 * k)])
    return (G * pn) @ G.T


def predict(x, P, dt, sigma_a, sigma_alpha, dt_ref=0.0):
    """Predict state x (13 + k) and covariance P in place, exploiting the block structure."""
    xc = x[:CAM_DIM]
    F, G = jacobians(xc, dt)
    Q = process_noise(G, dt, sigma_a, sigma_alpha, dt_ref)
    x[:CAM_DIM] = predict_state(xc, dt)
    Pcc = P[:CAM_DIM, :CAM_DIM]
    Pcf = P[:CAM_DIM, CAM_DIM:]
    new_cc = F @ Pcc @ F.T + Q
    new_cf = F @ Pcf
    P[:CAM_DIM, :CAM_DIM] = 0.5 * (new_cc + new_cc.T)
    P[:CAM_DIM, CAM_DIM:] = new_cf
    P[CAM_DIM:, :CAM_DIM] = new_cf.T
    return F, Q
