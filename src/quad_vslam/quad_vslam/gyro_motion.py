"""Gyro-driven camera motion model: the measured rate replaces the constant-angular-velocity guess.

Camera state x_c (13), laid out like the constant-velocity model so the rest of the filter
(features, measurement, update) is unchanged:

    x_c = [r^W (3), q^WC (4, w-first), v^W (3), b^C (3)]

where b^C is the gyro bias in camera axes [rad/s] (the slot that holds ω^C in the
thesis's model, eq. 4.10). The angular rate is an input: ω^C = R^CB ω_gyro − b^C. Over an
interval Δt with mean measured rate ω_m (camera axes):

    r' = r + (v + V)Δt,  q' = q ⊗ q((ω_m − b − n_g)Δt),  v' = v + V,  b' = b + n_b

V = aΔt (acceleration noise, as in the thesis), n_g the gyro rate noise averaged over Δt,
n_b the bias random walk (variance σ_b²Δt). n_g has two parts: the white noise (variance
σ_g²/Δt for a noise density σ_g) and a part proportional to the rate, (s |ω_m − b|)² T/Δt, so
that over an interval T (the frame interval, `dt_ref`) the rotation is uncertain by a fraction
s of itself: the gyro's rotation and the images' differ by the scale factor, by the axes'
misalignment to the camera and by the parallax of a rotation about a point behind the camera
(a hand, a gimbal), each in proportion to the rotation. Without it (s = 0) a fast turn's few
per cent of difference can only go into the bias.
Jacobians follow eq. 4.13–4.16 with ω replaced by ω_m − b:
F_qq = M_R(q(ωΔt)), F_qb = −M_L(q) ∂q(ωΔt)/∂ω.
"""
import numpy as np

from . import quaternion as quat

R_SL = slice(0, 3)
Q_SL = slice(3, 7)
V_SL = slice(7, 10)
B_SL = slice(10, 13)
CAM_DIM = 13


def predict_state(xc, omega_m, dt, qw=None):
    """f(x_c, ω_m, n = 0): the predicted 13-vector; omega_m in camera axes [rad/s]; qw, if
    given, is q((ω_m − b) Δt), already computed."""
    out = np.array(xc[:CAM_DIM], dtype=float)
    out[R_SL] = xc[R_SL] + xc[V_SL] * dt
    if qw is None:
        qw = quat.from_rotvec((omega_m - xc[B_SL]) * dt)
    out[Q_SL] = quat.mul(xc[Q_SL], qw)
    return out


def predict_with_noise(xc, omega_m, n, dt):
    """f(x_c, ω_m, n) for a noise sample n = [V, n_g, n_b] (finite-difference tests)."""
    x = np.array(xc[:CAM_DIM], dtype=float)
    x[V_SL] = x[V_SL] + n[0:3]
    out = predict_state(x, omega_m - n[3:6], dt)
    out[B_SL] = out[B_SL] + n[6:9]
    return out


# the constant parts of F and G (copied per step: cheaper than building them)
_F0 = np.eye(CAM_DIM)
_G0 = np.zeros((CAM_DIM, 9))
_G0[V_SL, 0:3] = np.eye(3)
_G0[B_SL, 6:9] = np.eye(3)
_DIAG3 = (np.arange(3), np.arange(3))


def jacobians(xc, omega_m, dt):
    """F = ∂f/∂x_c (13×13) and G = ∂f/∂n (13×9), n = [V, n_g, n_b]."""
    w = omega_m - xc[B_SL]
    return _jacobians(xc[Q_SL], w, quat.from_rotvec(w * dt), dt)


def _jacobians(q, w, qw, dt):
    """jacobians() given q, the rate w = ω_m − b and qw = q(w Δt)."""
    dq_dw = quat.left_matrix(q) @ quat.from_omega_dt_jacobian(w, dt)     # eq. 4.14–4.16
    F = _F0.copy()
    F[R_SL, V_SL][_DIAG3] = dt
    F[Q_SL, Q_SL] = quat.right_matrix(qw)                                # eq. 4.13
    F[Q_SL, B_SL] = -dq_dw
    G = _G0.copy()
    G[R_SL, 0:3][_DIAG3] = dt
    G[Q_SL, 3:6] = -dq_dw
    return F, G


def noise_variances(dt, sigma_a, gyro_noise, bias_walk, dt_ref=0.0, rate=0.0, scale_noise=0.0):
    """Diagonal of P_n for n = [V, n_g, n_b] over an interval dt [s].

    σ_a [unit/s²] like the constant-velocity model (scaled as continuous noise when
    dt_ref > 0), gyro_noise σ_g [rad/s/√Hz], bias_walk σ_b [rad/s²/√Hz]; scale_noise s [-]
    of the rate |ω_m − b| = rate [rad/s] (module docstring; over dt_ref, or dt when 0).
    """
    k = dt * dt_ref if dt_ref > 0.0 else dt * dt
    dt = max(dt, 1e-9)
    g = gyro_noise ** 2 / dt
    if scale_noise > 0.0:
        g += (scale_noise * rate) ** 2 * (dt_ref if dt_ref > 0.0 else dt) / dt
    return np.concatenate([np.full(3, sigma_a ** 2 * k), np.full(3, g),
                           np.full(3, bias_walk ** 2 * dt)])


def propagate_camera(xc, Pcc, segments, sigma_a, gyro_noise, bias_walk, dt_ref=0.0,
                     scale_noise=0.0):
    """Propagate the camera state and its covariance block over (dt, ω_m) segments.

    Returns (x_c', P_cc', Φ) with Φ the product of the F's, so that the camera–feature
    cross-covariance becomes Φ P_cf (features do not move).
    """
    x = np.array(xc[:CAM_DIM], dtype=float)
    P = np.array(Pcc, dtype=float)
    Phi = np.eye(CAM_DIM)
    for dt, w in segments:
        if dt <= 0.0:
            continue
        rate = w - x[B_SL]
        qw = quat.from_rotvec(rate * dt)
        F, G = _jacobians(x[Q_SL], rate, qw, dt)
        pn = noise_variances(dt, sigma_a, gyro_noise, bias_walk, dt_ref,
                             float(np.sqrt(rate @ rate)), scale_noise)
        x = predict_state(x, w, dt, qw)
        P = F @ P @ F.T + (G * pn) @ G.T
        Phi = F @ Phi
    x[Q_SL] /= np.linalg.norm(x[Q_SL])
    return x, 0.5 * (P + P.T), Phi


def predict(x, P, segments, sigma_a, gyro_noise, bias_walk, dt_ref=0.0, scale_noise=0.0):
    """Predict the full state x (13 + k) and P in place over the segments (block structure)."""
    xc, Pcc, Phi = propagate_camera(x[:CAM_DIM], P[:CAM_DIM, :CAM_DIM], segments, sigma_a,
                                    gyro_noise, bias_walk, dt_ref, scale_noise)
    x[:CAM_DIM] = xc
    P[:CAM_DIM, :CAM_DIM] = Pcc
    if x.size > CAM_DIM:
        cf = Phi @ P[:CAM_DIM, CAM_DIM:]
        P[:CAM_DIM, CAM_DIM:] = cf
        P[CAM_DIM:, :CAM_DIM] = cf.T


def segments_between(times, gyros, ta, tb):
    """(dt, mean rate) segments covering [ta, tb] from rate samples (times ascending).

    Rates are interpolated linearly between samples and held beyond the first and last
    (trapezoidal integration inside each segment). No samples → an empty list.
    """
    if tb <= ta or len(times) == 0:
        return []
    times = np.asarray(times, float)
    gyros = np.asarray(gyros, float).reshape(-1, 3)
    inner = times[(times > ta) & (times < tb)]
    pts = np.concatenate([[ta], inner, [tb]])
    if len(times) == 1:
        w = np.repeat(gyros, len(pts), axis=0)
    else:
        w = np.column_stack([np.interp(pts, times, gyros[:, i]) for i in range(3)])
    return [(float(pts[i + 1] - pts[i]), 0.5 * (w[i] + w[i + 1])) for i in range(len(pts) - 1)]
