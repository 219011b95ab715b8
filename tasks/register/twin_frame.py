"""The twin's own feature frame, from its labels completed by its geometry (frame conventions: docs/design.md).

A labelled patch lifted from one twin image is often one-sided or partial (half a mug's bottom, one
bevel of a knife's edge, one side of a drill's chuck), so the patch only says which feature it is:
plane -> the patch's plane, grown over the twin's coplanar surface connected to it, origin at the
middle of that face; edge -> the patch's line, z from the nearby material to the edge, the edge run
along the twin's outermost profile, origin halfway along it; vertex -> the axis of the twin's
material around the patch (through its middle), origin at the front-most surface on that axis.
"""
from __future__ import annotations

import numpy as np

from twinframe.core.artifacts import TwinFeature
from twinframe.core.errors import ConfigError
from twinframe.core.geometry import frame_from_axes, orthogonal_unit
from twinframe.core.lazy import lazy_import
from twinframe.tasks.frame_axis import end_face, lip_point, ring_end
from twinframe.tasks.frame_rim import rim_plane
from twinframe.tasks.register.twin import TwinSample, exposed, mesh_faces, sample_faces, sample_twin

spatial = lazy_import("scipy.spatial")
csgraph = lazy_import("scipy.sparse.csgraph")
sparse = lazy_import("scipy.sparse")
o3d = lazy_import("open3d")


def twin_feature_frame(twin: TwinFeature) -> tuple[np.ndarray, float]:
    """(4, 4) feature2twin and the feature's size in metres (plane: largest span, edge: length, vertex: 0)."""
    T, extent, _ = complete_feature(twin)
    return T, extent


def complete_feature(twin: TwinFeature, sample: TwinSample | None = None) -> tuple[np.ndarray, float, np.ndarray]:
    """feature2twin (4, 4), the feature's size (m) and the completed feature surface (K, 3) twin frame:
    the whole face, the edge's strip, the tip's end, whatever part of it the labels covered. `sample`,
    the twin's hull point cloud when the caller has it, saves sampling the surface again."""
    v, f, area, face_n, face_label = mesh_faces(twin)
    size = float(np.linalg.norm(v.max(0) - v.min(0)))
    if sample is None:
        sample = sample_twin(twin, float(np.clip(size / 150.0, 0.0008, 0.003)), max_points=20000)
    scene = sample.scene
    S, S_n = sample.points, sample.normals
    spacing = float(np.sqrt(area.sum() / max(len(S), 1)))
    idx = np.flatnonzero(face_label)
    L = L_n = np.zeros((0, 3))
    if len(idx):
        L, L_n = _exposed_sample(scene, v, f, area, face_n, idx, 16 * area[idx].sum() / spacing ** 2, 4000, size, 2)
    fp = np.asarray(twin.feature_points, np.float64).reshape(-1, 3)
    fp_n = None
    if len(fp) >= 10:
        closest = scene.compute_closest_points(o3d.core.Tensor(fp.astype(np.float32)))
        fp_n = face_n[closest["primitive_ids"].numpy().astype(np.int64)]
    if len(L) < 10:
        if fp_n is None:
            raise ConfigError(f"register: the twin labels {int((np.asarray(twin.mesh.part) == 1).sum())} feature "
                              f"vertices and has {len(fp)} feature points; expected a labelled feature (check reconstruct)")
        L, L_n = fp, fp_n
    centre = S.mean(0)
    o = L_n.mean(0)
    if np.linalg.norm(o) < 0.15 and fp_n is not None:          # a plate labelled on both sides: the image's side
        o = fp_n.mean(0)
    if np.linalg.norm(o) < 1e-6:
        o = L.mean(0) - centre
    o = o / np.linalg.norm(o)
    if twin.feature_type == "plane":
        dish = _dish(L, o, size)
        if dish is not None:                    # a hollow (a scoop): the plane of its rim, not of its floor
            return dish
        near = spatial.cKDTree(L).query(S, distance_upper_bound=0.003)[0] < np.inf     # the flat face by the labels
        out = _plane(np.concatenate([L, S[near]]), np.concatenate([L_n, S_n[near]]), S, S_n, o, spacing, size,
                     (v, f, area, face_n))
        end = end_face(S, S_n, L, out[0][:3, 2], size)
        if end is not None:                     # a round vessel's bottom or opening lies across its axis
            on, axis_out = end
            out = _plane(S[on], S_n[on], S, S_n, axis_out, spacing, size, (v, f, area, face_n))
        else:
            ring = ring_end(S, S_n, L, out[0][:3, 2])
            if ring is not None:                # labels round the inside of a rim: the opening across the axis
                T, band = ring
                out = (T, 2.0 * float(np.percentile(np.linalg.norm(np.cross(band - T[:3, 3], T[:3, 2]), axis=1), 95)),
                       band)
        return out
    if twin.feature_type == "edge":
        return _edge(L, S, o, centre, spacing, size)
    lip = lip_point(S, S_n, L, size)
    if lip is not None:                         # a spout: the rim's farthest reach, not an axis of its own
        near_lip = np.linalg.norm(S - lip[:3, 3], axis=1) < max(0.004, 0.03 * size)
        return lip, 0.0, S[near_lip] if near_lip.sum() >= 3 else L
    return _vertex(L, S, S_n, o, size)


def _plane(L, L_n, S, S_n, o, spacing, size, mesh):
    z = _dominant_normal(L_n, o)                                # a flat face beats the curved walls around it
    seed, seed_n = L, L_n
    tol = max(0.001, 0.005 * size)
    for _ in range(2):                                          # the face that looks along z, at its own level
        keep = seed_n @ z > np.cos(np.radians(15))              # (labels spilt onto a lower ledge are dropped)
        if keep.sum() < 10:
            break
        d = seed[keep] @ z
        hist, edges = np.histogram(d, bins=max(1, int(np.ceil(np.ptp(d) / tol))))
        mode = 0.5 * (edges[np.argmax(hist)] + edges[np.argmax(hist) + 1])
        keep[keep] = np.abs(d - mode) < 1.5 * tol
        seed, seed_n = seed[keep], seed_n[keep]
        if np.ptp(seed, axis=0).max() > 3 * spacing:
            z = _smallest_axis(seed, z)
    c = seed.mean(0)
    level = float(np.median((seed - c) @ z))
    cand = (np.abs((S - c) @ z - level) < tol) & (S_n @ z > np.cos(np.radians(20)))
    pts = np.concatenate([seed, S[cand]])
    face = pts[_connected_to(pts, len(seed), 2.5 * spacing)]
    if len(face) >= 10:
        z = _smallest_axis(face, z)
        face = _densify(face, z, c, level, tol, spacing, mesh)
    fc = face.mean(0)
    x = orthogonal_unit(np.linalg.eigh(np.cov((face - fc).T))[1][:, 2], z)
    y = np.cross(z, x)
    u, w = (face - fc) @ x, (face - fc) @ y
    d = (face - fc) @ z
    origin = fc + x * 0.5 * (u.max() + u.min()) + y * 0.5 * (w.max() + w.min()) + z * float(np.percentile(d, 97))
    return frame_from_axes(origin, z, x, z_is_unit=True), float(max(np.ptp(u), np.ptp(w))), face


def _dish(L, o, size, n_sectors: int = 36):
    """feature2twin (4, 4), size and rim points of a labelled hollow (K, 3) that opens toward o: its points
    curve up from a floor to a rim all round (a scoop), unlike a flat face, a ring (no floor) or a dome.
    The frame is the rim's plane: origin at the middle of the rim, z out of the concave side. None when
    the labels are no such hollow. A hollow labelled from one side (a spoon's bowl seen past its near wall)
    has its border low there and its smallest axis tilted toward it: the rim is the highest border points
    of each sector, the floor check asks that most sectors' rim stand high above the middle, and the rim's
    plane (trimmed of the low sectors) is taken as the hollow's up once more."""
    c = L.mean(0)
    n = _smallest_axis(L, o)
    e1 = orthogonal_unit(np.linalg.eigh(np.cov((L - c).T))[1][:, 2], n)
    rel = L - c
    for _ in range(2):
        e2 = np.cross(n, e1)
        d, u, v = rel @ n, rel @ e1, rel @ e2
        half_u, half_v = (0.5 * float(np.subtract(*np.percentile(a, [98, 2]))) for a in (u, v))
        if min(half_u, half_v) <= 0 or np.ptp(d) < 0.12 * np.sqrt(half_u * half_v) * 2:
            return None                                           # flat: a face, not a hollow
        mu, mv = 0.5 * (u.max() + u.min()), 0.5 * (v.max() + v.min())
        rad = np.hypot((u - mu) / half_u, (v - mv) / half_v)      # 0 in the middle, 1 at the border
        middle, border = rad < 0.35, rad > 0.75
        if middle.sum() < 5 or border.sum() < 5:
            return None                                           # no floor: a ring
        sector = np.floor((np.arctan2(v - mv, u - mu) + np.pi) / (2 * np.pi) * n_sectors).astype(np.int64) % n_sectors
        sectors = np.unique(sector[border])
        if len(sectors) < 0.75 * n_sectors:
            return None
        tops = np.array([d[border & (sector == k)].max() for k in sectors])
        rim_h, floor = float(np.median(tops)), float(np.median(d[middle]))
        if rim_h - floor < 0.5 * np.ptp(d):
            return None                                           # bulging toward o, or no floor below the rim
        # the sector's highest points are the rim there, unless they lie low (the far edge of labels that end
        # part way up an unseen wall)
        rim_idx, high = [], tops >= rim_h - 0.25 * (rim_h - floor)
        for k, top in zip(sectors[high], tops[high]):
            ins = np.flatnonzero(border & (sector == k))
            rim_idx.extend(ins[d[ins] > top - 0.001])
        rim = L[np.asarray(rim_idx, np.int64)]
        z, _ = rim_plane(rim, n, max(0.001, 0.005 * size))
        if float(z @ n) > np.cos(np.radians(1.0)):
            break
        n = z                                                     # the rim's plane is the hollow's up
    x = orthogonal_unit(e1, z)
    y = np.cross(z, x)
    rc = rim.mean(0)
    ru, rv = (rim - rc) @ x, (rim - rc) @ y
    mid = np.array([0.5 * (ru.max() + ru.min()), 0.5 * (rv.max() + rv.min())])
    if not high.all() and len(rim) >= 10:              # part of the rim unseen: an ellipse through the rest
        A = np.column_stack([ru ** 2, rv ** 2, ru, rv])
        ka, kb, kc, kd = np.linalg.lstsq(A, np.ones(len(rim)), rcond=None)[0]
        if ka > 0 and kb > 0:
            centre = np.array([-kc / (2 * ka), -kd / (2 * kb)])
            if np.linalg.norm(centre - mid) < 0.25 * min(np.ptp(ru), np.ptp(rv)):
                mid = centre
    origin = rc + x * mid[0] + y * mid[1]
    return frame_from_axes(origin, z, x, z_is_unit=True), float(np.sqrt(np.ptp(ru) * np.ptp(rv))), L


def _edge(L, S, o, centre, spacing, size):
    c = L.mean(0)
    evecs = np.linalg.eigh(np.cov((L - c).T))[1]
    x = evecs[:, 2] * (1.0 if evecs[:, 2] @ (c - centre) >= 0 else -1.0)      # heel (near the body) to tip
    t_lab = (L - c) @ x
    rho = float(np.clip(0.05 * size, 0.008, 0.02))
    rel = S - c
    tau = rel @ x
    perp = rel - np.outer(tau, x)
    dist = np.linalg.norm(perp, axis=1)
    near = (dist < rho) & (tau > t_lab.min() - rho) & (tau < t_lab.max() + rho)
    z = orthogonal_unit(-perp[near].mean(0), x) if near.sum() >= 10 and np.linalg.norm(perp[near].mean(0)) > 1e-4 \
        else orthogonal_unit(o, x)
    z = _across_blade(z, x, S, tau, dist, t_lab, rho, c)
    y = np.cross(z, x)
    zeta, eta = rel @ z, rel @ y
    band = float(np.clip(0.02 * size, 0.003, 0.01))
    strip = (np.abs(eta) < band) & (dist < 2 * rho)
    width = max(0.002, 2 * spacing)
    bins = np.floor(tau[strip] / width).astype(np.int64)
    if not len(bins):
        return frame_from_axes(c, z, x, z_is_unit=True), float(np.ptp(t_lab)), L
    lo_bin = bins.min()
    outer = np.full(bins.max() - lo_bin + 1, np.nan)
    np.fmax.at(outer, bins - lo_bin, zeta[strip])
    lab_bins = np.arange(int(np.floor(t_lab.min() / width)), int(np.floor(t_lab.max() / width)) + 1) - lo_bin
    lab_bins = lab_bins[(lab_bins >= 0) & (lab_bins < len(outer))]
    level = float(np.nanmedian(outer[lab_bins])) if len(lab_bins) and np.isfinite(outer[lab_bins]).any() \
        else float(np.nanmax(outer))
    on = np.isfinite(outer) & (np.abs(outer - level) < 0.003)
    first = last = int(lab_bins[len(lab_bins) // 2]) if len(lab_bins) else int(np.nanargmax(outer))
    for step in (-1, 1):
        k, gap = first if step < 0 else last, 0
        while 0 <= k + step < len(outer) and gap <= 1:
            k += step
            if on[k]:
                gap = 0
                first, last = min(first, k), max(last, k)
            elif np.isfinite(outer[k]):
                break
            else:
                gap += 1
    lo_t, hi_t = (first + lo_bin) * width, (last + lo_bin + 1) * width
    run = strip & (tau >= lo_t) & (tau < hi_t) & (zeta > level - 0.003)
    mid = 0.5 * (tau[run].min() + tau[run].max()) if run.any() else 0.5 * (lo_t + hi_t)
    origin = c + x * mid + z * level + y * float(np.median(eta[run])) if run.any() else c + x * mid + z * level
    if not run.any():
        return frame_from_axes(origin, z, x, z_is_unit=True), float(hi_t - lo_t), L
    return frame_from_axes(origin, z, x, z_is_unit=True), float(np.ptp(tau[run])), S[run]


BLADE_THIN = 0.25          # material near an edge this much thinner than wide is a blade
OUT_OF_BLADE_DEG = 45.0    # an edge's z farther than this out of its blade's plane points out of a face, not an edge
SIDE_SHARE = 0.1           # an offset across the blade under this share of its width tells no side (the
#                            surface sample spacing, 1-3 mm, is about 5 % of a 20-40 mm blade)


def _across_blade(z, x, S, tau, dist, t_lab, rho, c):
    """z itself, or, when the material along the labels is a blade (thin across, wide in its plane) and z points
    out of the blade's face (labels that cover the whole face, not a strip along one side: their nearby material
    surrounds them and says nothing), the direction across the blade in its plane towards the edge: a knife's
    edge runs along one long side, its z from the spine to that side (docs/design.md). The side is the one the
    labels lean to, else the one away from the handle (a knife's handle lies in line with its spine); raises
    ConfigError when neither tells, since either guess may be the spine."""
    blade = (dist < 2 * rho) & (tau > t_lab.min()) & (tau < t_lab.max())
    if blade.sum() < 30:
        return z
    n = np.linalg.eigh(np.cov((S[blade] - S[blade].mean(0)).T))[1][:, 0]
    w = orthogonal_unit(np.cross(n, x), x)
    lo, hi = np.percentile(S[blade] @ w, [2, 98])              # spreads without the odd end of a bolster
    width, middle = float(hi - lo), 0.5 * float(lo + hi)
    thick = float(np.subtract(*np.percentile(S[blade] @ n, [98, 2])))
    if thick > BLADE_THIN * width or abs(float(z @ n)) < np.sin(np.radians(OUT_OF_BLADE_DEG)):
        return z                                          # no blade, or z already lies across it
    lean = float(c @ w) - middle
    if abs(lean) >= SIDE_SHARE * width:
        return w if lean > 0 else -w
    # the handle just behind the heel (x runs heel to tip) against the blade's heel, where they meet: a blade
    # that tapers to its tip tilts x a little, and far along it that would shift the two apart
    heel = t_lab.min()
    handle = (tau < heel - rho) & (tau > heel - 4 * rho) & (dist < 4 * rho)
    at_heel = blade & (tau < heel + 2 * rho)
    if handle.sum() >= 30 and at_heel.sum() >= 10:
        lo, hi = np.percentile(S[at_heel] @ w, [2, 98])
        off = float(np.mean(S[handle] @ w)) - 0.5 * float(lo + hi)
        if abs(off) >= SIDE_SHARE * width:
            return -w if off > 0 else w
    raise ConfigError(
        "register: the twin's labelled feature covers the face of its blade rather than one edge, and neither the "
        "labels nor the handle tell which long side is the edge; the chosen twin image's mask spread over the "
        "blade (see the segment stage's masks in `twinframe report`), so no edge frame is given rather than one "
        "that may lie on the spine")


def _vertex(L, S, S_n, o, size):
    c = L.mean(0)
    span = float(np.linalg.norm(np.ptp(L, axis=0)))
    rho = float(np.clip(2 * span, 0.02, 0.04))
    ball = np.linalg.norm(S - c, axis=1) < rho
    if ball.sum() < 10:
        ball = np.argsort(np.linalg.norm(S - c, axis=1))[:50]
    m, a = S[ball].mean(0), _axis_of_revolution(S_n[ball])
    for _ in range(2):                 # the material in a slab around the patch is symmetric about the axis
        rel = S - m
        t = rel @ a
        tc = float((c - m) @ a)
        slab = (np.abs(t - tc) < rho) & (np.linalg.norm(rel - np.outer(t, a), axis=1) < 2 * rho)
        if slab.sum() < 10:
            break
        m, a = S[slab].mean(0), _axis_of_revolution(S_n[slab])
    along = float((c - m) @ a)
    z = a if (along if abs(along) > 1e-3 else float(o @ a)) >= 0 else -a    # toward the end the patch lies at
    pts = np.concatenate([S, L])
    rel = pts - m
    t = rel @ z
    lat = np.linalg.norm(rel - np.outer(t, z), axis=1)
    lab_rel = L - m
    lab_lat = np.linalg.norm(lab_rel - np.outer(lab_rel @ z, z), axis=1)
    r_lat = max(0.003, 1.2 * float(np.percentile(lab_lat, 90)))
    front = float(t[lat < r_lat].max()) if (lat < r_lat).any() else float(t.max())
    sel = S[ball]
    x = orthogonal_unit(np.linalg.eigh(np.cov((sel - sel.mean(0)).T))[1][:, 1], z)
    tip = pts[(lat < r_lat) & (t > front - max(0.004, r_lat))]
    return frame_from_axes(m + z * front, z, x, z_is_unit=True), 0.0, tip if len(tip) >= 3 else L


def _densify(face, z, c, level, tol, spacing, mesh):
    """The face resampled densely from the mesh triangles that lie in it (its middle to a fraction of the
    hull sample's spacing); triangles buried inside other parts are left out by staying near the samples."""
    v, f, area, face_n = mesh
    g = v[f].mean(1)
    tri = np.flatnonzero((np.abs((g - c) @ z - level) < tol) & (face_n @ z > np.cos(np.radians(20))))
    if not len(tri):
        return face
    d, _ = spatial.cKDTree(face).query(g[tri], distance_upper_bound=1.5 * spacing)
    tri = tri[np.isfinite(d)]
    if area[tri].sum() <= 0:
        return face
    n = int(np.clip(16 * area[tri].sum() / spacing ** 2, 200, 6000))
    pts, _ = sample_faces(v, f, area, tri, n, 3)
    return np.concatenate([face, pts])


def _axis_of_revolution(normals: np.ndarray) -> np.ndarray:
    """The direction most perpendicular to the surface normals: the axis of a shaft, a chuck, a tip."""
    return np.linalg.eigh(normals.T @ normals)[1][:, 0]


def _dominant_normal(normals: np.ndarray, toward: np.ndarray, cone_deg: float = 10.0) -> np.ndarray:
    """The normal direction shared by the most samples (a flat face's), among those facing `toward`."""
    cands = normals[normals @ toward > -0.2]
    if len(cands) < 3:
        cands = normals
    cands = cands[np.random.default_rng(0).choice(len(cands), min(400, len(cands)), replace=False)]
    support = (cands @ normals.T > np.cos(np.radians(cone_deg))).sum(1)
    best = cands[int(np.argmax(support))]
    near = normals[normals @ best > np.cos(np.radians(cone_deg))]
    n = near.mean(0)
    return n / np.linalg.norm(n)


def _exposed_sample(scene, v, f, area, face_n, idx, n, cap, size, seed):
    n = int(np.clip(n, 300, cap))
    pts, pick = sample_faces(v, f, area, idx, n, seed)
    normals = face_n[pick]
    keep = exposed(scene, pts, normals, size)
    if keep.sum() < 10:
        return pts, normals
    return pts[keep], normals[keep]


def _connected_to(points: np.ndarray, n_seed: int, radius: float) -> np.ndarray:
    """(N,) bool: points linked (steps < radius) to any of the first n_seed points."""
    pairs = spatial.cKDTree(points).query_pairs(radius, output_type="ndarray")
    n = len(points)
    graph = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = csgraph.connected_components(graph, directed=False)
    return np.isin(label, np.unique(label[:n_seed]))


def _smallest_axis(pts: np.ndarray, toward: np.ndarray) -> np.ndarray:
    e = np.linalg.eigh(np.cov((pts - pts.mean(0)).T))[1][:, 0]
    return e if e @ toward >= 0 else -e
