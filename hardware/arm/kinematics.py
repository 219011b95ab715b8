"""DOFBOT forward and analytic inverse kinematics (the pointing paper, Sections 3.1-3.2), vectorised over batches.

Joint angles q (..., 5) are the paper's theta_i in radians (DH theta_i = q_i + theta_offset_i). The
tool point sits d5 past the wrist centre along the tool z axis, which is the approach / pointing
direction. The IK decouples at the wrist: theta1 from the target's azimuth, theta2 and theta3 from
the shoulder-wrist triangle (elbow up and elbow down), theta4 from the tool pitch, theta5 from the
wanted roll. A 5-DOF arm can only point its tool inside the vertical plane through its base axis, so
the wanted direction is projected onto that plane and the angle lost is reported as a residual.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from twinframe.hardware.arm.model import ArmModel
from twinframe.hardware.arm.servo import servo_to_joint

OK, BAD_DIRECTION, DIRECTION_OFF_PLANE, TOO_FAR, TOO_CLOSE, JOINT_LIMIT, NOT_FINITE = range(7)
BRANCH_NAMES = ("front/elbow_down", "front/elbow_up", "back/elbow_down", "back/elbow_up")
_CHUNK = 1 << 16
_EPS = 1e-12
_TWO_PI = 2 * np.pi


@dataclass(frozen=True)
class IKResult:
    """Per target: success, q (..., 5) rad (NaN where it failed: never usable-looking values),
    branch index into BRANCH_NAMES (-1 on failure), orientation_residual_rad (angle between the
    wanted and the reachable tool direction), tool_dir (..., 3) the direction solved for, and a reason."""

    success: np.ndarray
    q: np.ndarray
    branch: np.ndarray
    orientation_residual_rad: np.ndarray
    tool_dir: np.ndarray
    reason_code: np.ndarray
    fail_joint: np.ndarray            # 0-based joint of the nearest limit violation, -1 if none
    fail_value_rad: np.ndarray        # that joint's value in the least-violating candidate
    wrist_distance_m: np.ndarray      # shoulder to wrist centre
    reach_m: tuple[float, float]      # (min, max) shoulder-to-wrist distance
    limits_rad: np.ndarray            # (5, 2)
    joint_names: tuple[str, ...]

    def reason(self, index: int | tuple = ()) -> str:
        """One sentence for one target: "" on success, else what failed with the value and the limit."""
        if self.reason_code.ndim and index == ():
            index = 0
        code = int(self.reason_code[index])
        if code == OK:
            return ""
        if code == NOT_FINITE:
            return "the target is not finite: its position or tool direction holds NaN or an infinite value"
        if code == BAD_DIRECTION:
            return "the wanted tool direction has zero length"
        if code == DIRECTION_OFF_PLANE:
            return ("the wanted tool direction is perpendicular to the arm's vertical plane through the target, "
                    "which a 5-DOF arm cannot point along")
        dist = float(self.wrist_distance_m[index])
        lo, hi = self.reach_m
        if code in (TOO_FAR, TOO_CLOSE):
            return (f"out of reach: the wrist centre would be {dist:.4f} m from the shoulder, "
                    f"the arm reaches {lo:.4f}..{hi:.4f} m")
        j = int(self.fail_joint[index])
        v = np.degrees(float(self.fail_value_rad[index]))
        a, b = np.degrees(self.limits_rad[j])
        return (f"joint {j + 1} ({self.joint_names[j]}) would be at {v:.2f} deg, outside its limit "
                f"[{a:.2f}, {b:.2f}] deg in every IK branch")

    @property
    def reasons(self) -> list[str]:
        return [self.reason(i) for i in np.ndindex(self.success.shape)]


def fk(model: ArmModel, q: np.ndarray) -> np.ndarray:
    """q (..., 5) rad -> (..., 4, 4) float64 tool2base transform (tool z = pointing direction)."""
    return _chain(model, np.asarray(q, np.float64))[-1]


def fk_points(model: ArmModel, q: np.ndarray) -> np.ndarray:
    """q (..., 5) rad -> (..., 5, 3) base, shoulder, elbow, wrist centre and tool point positions (m)."""
    Ts = _chain(model, np.asarray(q, np.float64))
    pts = [np.zeros(Ts[0].shape[:-2] + (3,))] + [Ts[i][..., :3, 3] for i in (0, 1, 2, 4)]
    return np.stack(pts, axis=-2)


def ik(model: ArmModel, target_pos: np.ndarray, tool_dir: np.ndarray, q_current: Optional[np.ndarray] = None,
       tool_x: Optional[np.ndarray] = None) -> IKResult:
    """Analytic IK for targets (..., 3) m with wanted tool directions (..., 3).

    q_current (..., 5) or (5,) rad picks, among the branches inside the joint limits, the one nearest
    to it (default: the model's home pose) and gives theta5 when tool_x is None; tool_x (..., 3), when
    given, is the wanted tool x axis (roll), projected square to the reachable tool direction.
    """
    pos = np.asarray(target_pos, np.float64)
    shape = pos.shape[:-1]
    d = np.broadcast_to(np.asarray(tool_dir, np.float64), shape + (3,)).reshape(-1, 3)
    p = pos.reshape(-1, 3)
    if q_current is None:
        q_current = servo_to_joint(model, model.pose_servo_deg())
    qc = np.broadcast_to(np.asarray(q_current, np.float64), shape + (5,)).reshape(-1, 5)
    tx = None if tool_x is None else np.broadcast_to(np.asarray(tool_x, np.float64), shape + (3,)).reshape(-1, 3)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):   # non-finite targets get NOT_FINITE
        parts = [_ik_flat(model, p[i:i + _CHUNK], d[i:i + _CHUNK], qc[i:i + _CHUNK],
                          None if tx is None else tx[i:i + _CHUNK]) for i in range(0, max(len(p), 1), _CHUNK)]
    out = {k: np.concatenate([pt[k] for pt in parts]) for k in parts[0]}
    L = model.links
    return IKResult(
        success=out["success"].reshape(shape), q=out["q"].reshape(shape + (5,)),
        branch=out["branch"].reshape(shape), orientation_residual_rad=out["residual"].reshape(shape),
        tool_dir=out["dir"].reshape(shape + (3,)), reason_code=out["code"].reshape(shape),
        fail_joint=out["fail_joint"].reshape(shape), fail_value_rad=out["fail_value"].reshape(shape),
        wrist_distance_m=out["wrist"].reshape(shape), reach_m=(abs(L.a2_m - L.a3_m), L.a2_m + L.a3_m),
        limits_rad=model.limits_rad, joint_names=tuple(model.joint_names))


def ik_tilted(model: ArmModel, target_pos: np.ndarray, tool_dir: np.ndarray, q_current: Optional[np.ndarray] = None,
              max_tilt_deg: float = 0.0, step_deg: float = 1.0, tool_x: Optional[np.ndarray] = None) -> IKResult:
    """IK that, where the wanted direction is out of reach, tilts the tool in the arm's plane by the
    smallest multiple of step_deg up to max_tilt_deg that the joints allow; the residual then holds
    the whole angle between the wanted and the used direction. target_pos (..., 3), tool_dir (..., 3)."""
    first = ik(model, target_pos, tool_dir, q_current, tool_x)
    n_steps = int(np.floor(max_tilt_deg / step_deg + 1e-9)) if step_deg > 0 else 0
    if n_steps == 0 or bool(np.all(first.success)):
        return first
    pos = np.asarray(target_pos, np.float64).reshape(-1, 3)
    shape = first.success.shape
    d0 = first.tool_dir.reshape(-1, 3)
    want = np.broadcast_to(np.asarray(tool_dir, np.float64), shape + (3,)).reshape(-1, 3)
    want = want / np.maximum(np.linalg.norm(want, axis=-1, keepdims=True), _EPS)
    todo = np.flatnonzero(~first.success.reshape(-1) & np.isfinite(d0).all(-1))
    if len(todo) == 0:
        return first
    tilts = np.radians(step_deg) * np.array([s * k for k in range(1, n_steps + 1) for s in (1, -1)])
    # tilt about the arm plane's normal: d(t) = cos t d0 + sin t (n x d0), n = z x e_r
    er = pos[todo, :2] / np.maximum(np.linalg.norm(pos[todo, :2], axis=-1, keepdims=True), _EPS)
    nrm = np.stack([-er[:, 1], er[:, 0], np.zeros(len(todo))], -1)
    perp = np.cross(nrm, d0[todo])
    dirs = np.cos(tilts)[None, :, None] * d0[todo, None, :] + np.sin(tilts)[None, :, None] * perp[:, None, :]
    qc = None if q_current is None else np.broadcast_to(np.asarray(q_current, np.float64), shape + (5,)).reshape(-1, 5)[todo, None, :]
    txs = None if tool_x is None else np.broadcast_to(np.asarray(tool_x, np.float64), shape + (3,)).reshape(-1, 3)[todo, None, :]
    res = ik(model, np.repeat(pos[todo, None, :], len(tilts), 1), dirs, qc, txs)
    pick = np.argmax(res.success, axis=1)
    rows = np.arange(len(todo))
    found = res.success[rows, pick]
    keys = ("success", "q", "branch", "orientation_residual_rad", "tool_dir", "reason_code", "fail_joint",
            "fail_value_rad", "wrist_distance_m")
    fields = {k: getattr(first, k).reshape((-1,) + getattr(first, k).shape[len(shape):]).copy() for k in keys}
    idx = todo[found]
    sel = (rows[found], pick[found])
    for k in fields:
        fields[k][idx] = getattr(res, k)[sel]
    used = fields["tool_dir"][idx]
    fields["orientation_residual_rad"][idx] = np.arccos(np.clip(np.sum(used * want[idx], -1), -1.0, 1.0))
    fields = {k: v.reshape(shape + v.shape[1:]) for k, v in fields.items()}
    return IKResult(**fields, reach_m=first.reach_m, limits_rad=first.limits_rad, joint_names=first.joint_names)


def _dh_matrices(theta: np.ndarray, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    T = np.zeros(theta.shape + (4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 2], T[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = sa, ca, d
    T[..., 3, 3] = 1.0
    return T


def _chain(model: ArmModel, q: np.ndarray) -> list[np.ndarray]:
    """Transforms joint_i2base for i = 1..5, each (..., 4, 4)."""
    out, T = [], None
    for i, (off, d, a, alpha) in enumerate(model.dh_array):
        A = _dh_matrices(q[..., i] + off, d, a, alpha)
        T = A if T is None else T @ A
        out.append(T)
    return out


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.mod(a + np.pi, 2 * np.pi) - np.pi


def _ik_flat(model: ArmModel, p: np.ndarray, d: np.ndarray, qc: np.ndarray, tx: Optional[np.ndarray]) -> dict:
    n = len(p)
    L = model.links
    d1, a2, a3, d5 = L.d1_m, L.a2_m, L.a3_m, L.d5_m
    off = model.dh_array[:, 0]
    lim = model.limits_rad
    code = np.zeros(n, np.int8)

    dx, dy, d_z = d[:, 0], d[:, 1], d[:, 2]
    dn = np.sqrt(dx * dx + dy * dy + d_z * d_z)
    code[dn < _EPS] = BAD_DIRECTION
    code[~(np.isfinite(p).all(axis=1) & np.isfinite(d).all(axis=1))] = NOT_FINITE   # not an IK failure: a bad input
    px, py, pz = p[:, 0], p[:, 1], p[:, 2]
    rxy = np.hypot(px, py)
    on_axis = rxy < 1e-9
    if on_axis.any():   # the target fixes no plane: take the one holding the direction, else keep theta1
        th1 = np.arctan2(py, px)
        dxy = np.hypot(dx, dy)
        th1 = np.where(on_axis, np.where(dxy > 1e-9, np.arctan2(dy, dx), qc[:, 0] + off[0]), th1)
        c1, s1 = np.cos(th1), np.sin(th1)
    else:
        th1 = np.arctan2(py, px)
        c1, s1 = px / rxy, py / rxy
    d_r = dx * c1 + dy * s1
    d_n = dy * c1 - dx * s1
    d_in = np.hypot(d_r, d_z)
    code[(code == OK) & (d_in < 1e-9 * np.maximum(dn, _EPS))] = DIRECTION_OFF_PLANE
    residual = np.arctan2(np.abs(d_n), d_in)
    d_in = np.maximum(d_in, _EPS)
    d_r = d_r / d_in
    d_z = d_z / d_in
    r = px * c1 + py * s1

    # wrist centre in the arm plane (front branch), relative to the shoulder
    x = r - d5 * d_r
    y = pz - d5 * d_z - d1
    h2 = x * x + y * y
    c3 = (h2 - (a2 * a2 + a3 * a3)) / (2 * a2 * a3)
    code[(code == OK) & (c3 > 1 + 1e-12)] = TOO_FAR
    code[(code == OK) & (c3 < -1 - 1e-12)] = TOO_CLOSE
    np.clip(c3, -1.0, 1.0, out=c3)
    s3 = np.sqrt(1.0 - c3 * c3)
    t3d = np.arctan2(s3, c3)                          # DH theta3, elbow down; elbow up is -t3d
    al = np.arctan2(a3 * s3, a2 + a3 * c3)            # elbow down; elbow up is -al
    bf = np.arctan2(y, x)                             # front; back is pi - bf
    sf = np.arctan2(d_r, -d_z)                        # front; back is -sf
    # candidates: front/down, front/up, back/down, back/up
    t1f = th1 - off[0]
    q1 = np.stack([t1f, t1f, t1f + np.pi, t1f + np.pi], 1)
    t3 = np.stack([t3d, -t3d, t3d, -t3d], 1)
    t2 = np.stack([bf - al, bf + al, np.pi - bf - al, np.pi - bf + al], 1)
    sig = np.stack([sf, sf, -sf, -sf], 1)
    q4 = sig - t2 - t3
    q2, q3 = t2 - off[1], t3 - off[2]
    q4 -= off[3]
    for a in (q1, q2, q3, q4):
        a -= _TWO_PI * np.rint(a * (1.0 / _TWO_PI))
    lo5 = lim[4, 0]
    if tx is None:
        q5 = np.repeat((lo5 + np.mod(qc[:, 4] - lo5, _TWO_PI))[:, None], 4, 1)
    else:
        roll = _roll(tx, c1, s1, d_r, d_z, sf, off[4])
        q5 = lo5 + np.mod(np.stack([roll[:, 0], roll[:, 0], roll[:, 1], roll[:, 1]], 1) - lo5, _TWO_PI)
    qs = (q1, q2, q3, q4, q5)
    valid = (code == OK)[:, None]
    for j, a in enumerate(qs):
        valid = valid & (a >= lim[j, 0]) & (a <= lim[j, 1])
    dist = sum((a - qc[:, j:j + 1]) ** 2 for j, a in enumerate(qs))
    dist[~valid] = np.inf
    best = np.argmin(dist, 1)
    success = valid.any(1)
    rows = np.arange(n)
    q_out = np.stack([a[rows, best] for a in qs], 1)
    q_out[~success] = np.nan
    fail_joint = np.full(n, -1, np.int8)
    fail_value = np.full(n, np.nan)
    lim_fail = np.flatnonzero((code == OK) & ~success)
    code[lim_fail] = JOINT_LIMIT
    if len(lim_fail):
        qf = np.stack([a[lim_fail] for a in qs], -1)                       # (k, 4, 5)
        viol = np.maximum(lim[:, 0] - qf, 0.0) + np.maximum(qf - lim[:, 1], 0.0)
        least = np.argmin(viol.sum(-1), 1)
        k = np.arange(len(lim_fail))
        worst = np.argmax(viol[k, least], 1)
        fail_joint[lim_fail] = worst
        fail_value[lim_fail] = qf[k, least, worst]
    used = np.stack([d_r * c1, d_r * s1, d_z], 1)
    return {"success": success, "q": q_out, "branch": np.where(success, best, -1).astype(np.int8),
            "residual": residual, "dir": used, "code": code, "fail_joint": fail_joint,
            "fail_value": fail_value, "wrist": np.sqrt(h2)}


def _roll(tx: np.ndarray, c1, s1, d_r, d_z, sf: np.ndarray, off5: float) -> np.ndarray:
    """theta5 (n, 2 base branches: front, back) putting the tool x axis nearest to tx."""
    out = np.empty((len(sf), 2))
    z4 = np.stack([d_r * c1, d_r * s1, d_z], 1)
    ez = np.array([0.0, 0.0, 1.0])
    for b, sgn in enumerate((1.0, -1.0)):
        er = np.stack([sgn * c1, sgn * s1, np.zeros_like(c1)], 1)
        sig = sgn * sf
        x4 = np.cos(sig)[:, None] * er + np.sin(sig)[:, None] * ez
        y4 = np.cross(z4, x4)
        out[:, b] = np.arctan2(np.einsum("ij,ij->i", tx, y4), np.einsum("ij,ij->i", tx, x4)) - off5
    return out
