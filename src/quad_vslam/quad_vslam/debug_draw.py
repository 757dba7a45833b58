"""Debug view like thesis Fig. 4.2: predictions, search ellipses and matches on the image."""
import cv2
import numpy as np


def draw(image, debug, chi2=5.991):
    """mono8 image + FrameDebug → bgr8 image.

    Yellow: predicted position and its χ² search ellipse; green: matched position;
    red: predicted but not matched; blue: features added in this frame.
    """
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if debug is None:
        return out
    for k in range(len(debug.fids)):
        u, v = debug.uv_pred[k]
        S = debug.S[k]
        evals, evecs = np.linalg.eigh(S)
        evals = np.maximum(evals, 1e-9)
        axes = (int(round(np.sqrt(chi2 * evals[1]))), int(round(np.sqrt(chi2 * evals[0]))))
        ang = float(np.degrees(np.arctan2(evecs[1, 1], evecs[0, 1])))
        centre = (int(round(u)), int(round(v)))
        cv2.ellipse(out, centre, axes, ang, 0, 360, (0, 255, 255), 1, cv2.LINE_AA)
        cv2.drawMarker(out, centre, (0, 255, 255), cv2.MARKER_CROSS, 6, 1)
        if debug.matched[k]:
            mu, mv = debug.uv_meas[k]
            cv2.rectangle(out, (int(mu) - 10, int(mv) - 10), (int(mu) + 10, int(mv) + 10),
                          (0, 220, 0), 1)
        else:
            cv2.circle(out, centre, 3, (0, 0, 255), -1)
        cv2.putText(out, str(int(debug.fids[k])), (centre[0] + 6, centre[1] - 6),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 0), 1, cv2.LINE_AA)
    for u, v in debug.uv_new:
        cv2.circle(out, (int(round(u)), int(round(v))), 6, (255, 80, 0), 1, cv2.LINE_AA)
    return out
