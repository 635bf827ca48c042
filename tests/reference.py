"""The control step as a textbook writes it (SPEC §2–§4), plain numpy and a pseudo-inverse: the oracle the
compiled step (drakevs.core.step) is tested against. Slow and obvious on purpose; shares no code with drakevs."""
import numpy as np
from scipy.spatial.transform import Rotation

# SPEC §3: (point rows, point weight, log depth, pose rows, pose weight) of each method.
METHODS = {"ibvs": ("all", "1", False, False, "1"), "pbvs": ("none", "1", False, True, "1"),
           "2.5d": ("ref", "1", True, "rot", "1"), "kc2011": ("all", "h", False, True, "1"),
           "hybrid": ("all", "l1", False, True, "l2"), "hybrid-ibvs": ("all", "1", False, True, "q"),
           "hybrid-pbvs": ("all", "w2d", False, True, "1"),
           # The constrained laws weigh their rows as pbvs and hybrid do (their V is the QP's, docs/qp.md).
           "qp": ("none", "1", False, True, "1"), "hybrid-qp": ("all", "l1", False, True, "l2")}


def skew(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def L_theta_u(tu):
    theta = np.linalg.norm(tu)
    u = tu / theta if theta > 0 else np.zeros(3)
    sinc = lambda x: np.sinc(x / np.pi)
    return np.eye(3) + theta / 2 * skew(u) + (1 - sinc(theta) / sinc(theta / 2) ** 2) * skew(u) @ skew(u)


def stack(xy, Z, xy_des, Z_des, X_CdesC, s, interaction="current"):
    """e (3N+6,), J (3N+6, 6): points (x, y interleaved), log Z, t/s, θu; J current, desired or mean."""
    def J_at(xy, Z, R, tu):
        rows = []
        for (x, y), z in zip(xy, Z):
            rows += [[-1 / z, 0, x / z, x * y, -(1 + x * x), y], [0, -1 / z, y / z, 1 + y * y, -x * y, -x]]
        rows += [[0, 0, -1 / z, -y, x, 0] for (x, y), z in zip(xy, Z)]
        return np.vstack([rows, np.hstack([R / s, np.zeros((3, 3))]), np.hstack([np.zeros((3, 3)), L_theta_u(tu)])])
    tu = Rotation.from_matrix(X_CdesC[:3, :3]).as_rotvec()
    e = np.concatenate([(xy - xy_des).ravel(), np.log(Z / Z_des), X_CdesC[:3, 3] / s, tu])
    J_cur, J_des = J_at(xy, Z, X_CdesC[:3, :3], tu), J_at(xy_des, Z_des, np.eye(3), np.zeros(3))
    return e, {"current": J_cur, "desired": J_des, "mean": (J_cur + J_des) / 2}[interaction]


def weights(method, pixels, vis, p, a, s, P, width, height, q=None, q_lim=None, k=0):
    """w (3N+6,) of SPEC §4; P: WeightParams. vis in [0, 1] multiplies the point rows."""
    points, pw, log_depth, pose, qw = METHODS[method]
    n = len(vis)
    G = lambda x, sigma: np.exp(-x ** 2 / (2 * sigma ** 2))
    u, v = pixels[:, 0], pixels[:, 1]
    d = np.minimum.reduce([u - P.margin_u, v - P.margin_v, width - P.margin_u - u, height - P.margin_v - v])
    d = np.where((vis > 0) & np.isfinite(d), np.maximum(d, 0), 0)
    w2d = G(d.min(), P.sigma_d)
    t = np.clip(np.dot(p - a, -a) / np.dot(a, a), 0, 1) if np.dot(a, a) > 0 else 0.0
    w3d = G(np.linalg.norm(p - a - t * (-a)), P.sigma_r * s)
    lam1 = w2d / (w2d + w3d)

    def h(c, top):  # Kermorgant & Chaumette, capped
        lo, hi = P.rho * top, top - P.rho * top
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.where(c > hi, (c - hi) / (top - c), np.where(c < lo, (lo - c) / c, 0.0))
        return np.minimum(np.where(np.isnan(c), 0.0, np.where((c >= top) | (c <= 0), np.inf, out)), P.kc_h_max)
    g = {"1": np.ones((n, 2)), "l1": np.full((n, 2), lam1), "w2d": np.full((n, 2), w2d),
         "h": np.stack([h(u, width), h(v, height)], -1)}[pw] * np.nan_to_num(vis)[:, None]
    sel = np.arange(n) == k if points == "ref" else np.full(n, points == "all")
    w = np.zeros(3 * n + 6)
    w[:2 * n] = np.where(sel[:, None], g, 0).ravel()
    w[2 * n:3 * n] = np.where(sel & log_depth, np.nan_to_num(vis), 0)
    margin = 0.0 if q is None else max(np.min(np.minimum(q - q_lim[0], q_lim[1] - q)), 0)
    g_pose = {"1": 1.0, "l2": 1 - lam1, "q": 0.0 if q is None else G(margin, P.sigma_q)}[qw]
    w[3 * n + 3 * (pose == "rot"):] = g_pose if pose else 0.0
    return w


def law(e, J, w, gain):
    """V = −μ (ΛJ)⁺ Λe; rows of weight 0 drop out (they may be NaN)."""
    keep = w != 0
    return -gain * np.linalg.pinv(w[keep, None] * J[keep]) @ (w[keep] * e[keep])
