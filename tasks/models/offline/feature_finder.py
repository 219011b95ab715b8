"""Where the task's feature lies on a user's twin mesh that has none marked (twin.mesh without twin.feature_points).

Candidate regions come from the mesh's own geometry, by the kind of feature the task needs; the one chosen is the
one the frame conventions of docs/design.md describe, by a rule written once per kind of feature (not per mesh):

- flat faces: region growing over faces that keep a seed's normal and stay in its plane;
- openings (a mug's, cup's, bowl's mouth, a spoon's scoop): the regions of the mesh's convex hull that the surface
  does not fill (rays from the hull inwards travel through air), with the rim round them;
- tips: the two ends of the principal axis;
- edges: the thin part of the tool (slices thinner than half the thickest) and its two long sides.

Which candidate the task needs follows from the knowledge base's feature key (ROLES below): a striking face is the
flat face at an end of the head, across the handle; a bottom is the flat face the object stands on, opposite its
opening; a cooking or serving surface is the inner flat surface that faces out of the opening (or away from the
support); a tip is the end of the principal axis where the tool is thinnest. When the best two candidates score
about equally (the second at AMBIGUOUS_RATIO of the first or more: the two faces of a mallet, both sides of a flat
blade) nothing is guessed: a ConfigError lists the candidates' centres so the user can mark one.

The result is a few points on the chosen region (and, for an opening, its rim circle), which user_twin turns into
the feature region and frame exactly as it does for points a user marked.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from twinframe.core.errors import ConfigError
from twinframe.core.lazy import lazy_import

o3d = lazy_import("open3d")
trimesh = lazy_import("trimesh")
csgraph = lazy_import("scipy.sparse.csgraph")
sparse = lazy_import("scipy.sparse")

# feature key (configs/knowledge) -> the rule that finds it; other keys fall back to their feature type's rule
ROLES: dict[str, str] = {
    "striking_face": "head_face", "bottom": "support", "opening": "mouth", "scoop": "mouth",
    "cooking_surface": "inner", "serving_surface": "inner", "dispensing_top": "cap", "blade": "flat",
    "head_face": "head_side", "tip": "thin_end", "chuck_tip": "thin_end", "jaw_tips": "thin_end",
    "spout": "spout", "cutting_edge": "edge", "blade_edge": "edge",
}
TYPE_ROLES = {"plane": "flat", "vertex": "thin_end", "edge": "edge"}
AMBIGUOUS_RATIO = 0.8          # a runner-up scoring this fraction of the best is as likely: refuse
MAX_FACES = 60000              # larger meshes are decimated for the search (the region is regrown on the full mesh)
FLAT_ANGLE_DEG = 12.0          # a flat region's faces keep its seed's normal within this angle
SAMPLES = 20000                # surface samples for the axis and end measures


@dataclass
class Candidate:
    """A possible feature region: a few marked points on it, its centre, its score and what it is, in words."""

    points: np.ndarray
    centre: np.ndarray
    score: float
    what: str
    ring: tuple[np.ndarray, np.ndarray, float] | None = None
    extra: dict = field(default_factory=dict)
    support: tuple[np.ndarray, np.ndarray] | None = None     # a face it stands on: (footprint centre, outward normal)


def find_feature(tm, feature_key: str, feature_type: str, feature_name: str, source: str, scale: float,
                 ) -> Candidate:
    """The chosen candidate for the task's feature on `tm` (a trimesh in metres, normals fixed): its marked points
    (K, 3) on the surface, the rim circle for an opening, the support plane for a face it stands on, and `what`
    (why it was chosen). Raises ConfigError when no candidate is found or two are about as likely, listing the
    candidates' centres in the mesh file's units (`scale`: metres per file unit)."""
    role = ROLES.get(feature_key, TYPE_ROLES.get(feature_type, "flat"))
    g = _Geometry(tm)
    cands = sorted(_RULES[role](g), key=lambda c: -c.score)
    what = f"the {feature_name} ({feature_type})"
    if not cands:
        raise ConfigError(f"twin: found no candidate for {what} on {source!r} by its rule ({RULE_WORDS[role]}); "
                          f"mark it with twin.feature_points: a few [x, y, z] points on it, in the mesh file's "
                          "coordinates and units")
    if len(cands) > 1 and cands[1].score >= AMBIGUOUS_RATIO * cands[0].score:
        listed = "; ".join(f"{c.what} at {np.round(c.centre / scale, 4).tolist()} (score {c.score:.3g})"
                           for c in cands[:4])
        raise ConfigError(f"twin: cannot tell {what} on {source!r} from its geometry: {len(cands)} candidates, the "
                          f"best two about equally likely ({RULE_WORDS[role]}): {listed}. Mark the right one with "
                          "twin.feature_points: a few [x, y, z] points on it (e.g. its centre above), in the mesh "
                          "file's coordinates and units")
    best = cands[0]
    runner = f"; next {cands[1].what} scored {cands[1].score:.3g}" if len(cands) > 1 else ""
    best.what = f"{best.what} at {np.round(best.centre / scale, 4).tolist()}, score {best.score:.3g} " \
                f"({RULE_WORDS[role]}){runner}"
    return best


RULE_WORDS = {
    "head_face": "a flat face at the head's end, across the handle axis",
    "support": "the flat face it stands on, opposite its opening",
    "mouth": "the rim of the largest opening, with air at its centre",
    "inner": "the inner flat surface facing out of the opening",
    "cap": "the end face along the long axis, opposite the face it stands on",
    "flat": "the largest flat face",
    "head_side": "a flat side of the head, at the wide end of the long axis",
    "thin_end": "the end of the principal axis where the tool is thinnest",
    "spout": "the point of the opening's rim farthest from its axis",
    "edge": "the thinner long side of the blade",
}


class _Geometry:
    """Shared measures of one mesh, each computed on first use: the search copy, its flat regions, its hull's
    open regions (mouths), surface samples and principal axes."""

    def __init__(self, tm):
        self.full = tm
        merged = trimesh.Trimesh(np.asarray(tm.vertices), np.asarray(tm.faces), process=True)   # shared edges
        merged.fix_normals()
        self.tm = _decimated(merged)
        self.size = float(np.linalg.norm(np.ptp(tm.vertices, axis=0)))
        self.tol = max(0.0008, 0.005 * self.size)            # "in one plane" and "on the surface"
        self._flat = self._mouths = self._supports = None
        pts, _ = trimesh.sample.sample_surface(tm, SAMPLES, seed=0)
        self.samples = np.asarray(pts, np.float64)
        self.centre = self.samples.mean(0)
        c = self.samples - self.centre
        _, s, vt = np.linalg.svd(c, full_matrices=False)
        self.axes, self.spread = vt, s / np.sqrt(len(c))      # rows: long, middle, thin
        from twinframe.tasks.raycast import raycasting_scene
        self.scene = raycasting_scene(np.asarray(tm.vertices), np.asarray(tm.faces))

    # -- flat regions -----------------------------------------------------------------------------------------
    def flat(self) -> list[dict]:
        if self._flat is None:         # without faces inside the body (where pieces of a mesh overlap)
            self._flat = [r for r in _flat_regions(self.tm, FLAT_ANGLE_DEG, self.tol, self.size)
                          if not self.inside(r["centroid"] + 2 * self.tol * r["normal"])]
        return self._flat

    def inside(self, p: np.ndarray) -> bool:
        """Whether `p` is inside the material: most of six rays from it cross the surface an odd number of times."""
        dirs = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64)
        dirs = dirs @ np.linalg.qr(np.array([[1.0, 0.3, 0.2], [0.1, 1.0, 0.4], [0.3, 0.2, 1.0]]))[0]   # off-axis
        rays = np.concatenate([np.broadcast_to(p, dirs.shape), dirs], 1).astype(np.float32)
        n = self.scene.count_intersections(o3d.core.Tensor(rays)).numpy()
        return int(np.sum(n % 2 == 1)) >= 4

    # -- the convex hull: open regions (mouths) and covered ones (what it stands on) --------------------------------
    def hull_regions(self) -> tuple[list[dict], list[dict]]:
        if self._mouths is None:
            self._mouths, self._supports = [], []
            hull = self.full.convex_hull
            for r in _flat_regions(hull, 10.0, self.tol, self.size, min_area_frac=0.01):
                pts = _area_samples(hull, r["faces"], 300)
                depth = self._depth(pts, r["normal"])
                covered = float(np.mean(depth <= 2 * self.tol))
                r["covered"], r["depth"] = covered, float(np.median(np.minimum(depth, self.size)))
                (self._supports if covered >= 0.5 else self._mouths).append(r)
                r["hull_points"] = pts
        return self._mouths, self._supports

    def _depth(self, pts: np.ndarray, n: np.ndarray) -> np.ndarray:
        """How far rays from just outside the hull travel inwards (-n) before meeting the surface (inf: never)."""
        o = pts + 2 * self.tol * n
        d = np.broadcast_to(-n, o.shape)
        t = self.scene.cast_rays(o3d.core.Tensor(np.concatenate([o, d], 1).astype(np.float32)))["t_hit"].numpy()
        return np.asarray(t, np.float64) - 2 * self.tol

    def air(self, p: np.ndarray) -> float:
        return float(self.scene.compute_distance(o3d.core.Tensor(p[None, :].astype(np.float32))).numpy()[0])

    def escapes(self, p: np.ndarray, n: np.ndarray) -> bool:
        o = (p + 2 * self.tol * n)[None, :]
        ray = np.concatenate([o, n[None, :]], 1).astype(np.float32)
        return bool(np.isinf(self.scene.cast_rays(o3d.core.Tensor(ray))["t_hit"].numpy()[0]))

    def mouth_rings(self) -> list[Candidate]:
        """Each open hull region whose rim goes round air: its circle and a score (area x how open x how round)."""
        out = []
        mouths, _ = self.hull_regions()
        v = np.asarray(self.full.vertices)
        for r in mouths:
            n, c0 = r["normal"], r["centroid"]
            near = v[np.abs((v - c0) @ n) <= 2 * self.tol]
            radius0 = np.sqrt(r["area"] / np.pi)
            near = near[np.linalg.norm((near - c0) - ((near - c0) @ n)[:, None] * n, axis=1) <= 1.5 * radius0]
            if len(near) < 8:
                continue
            a, b = _plane_axes(n)
            uv = np.stack([(near - c0) @ a, (near - c0) @ b], 1)
            A = np.column_stack([2 * uv, np.ones(len(uv))])
            sol, *_ = np.linalg.lstsq(A, (uv ** 2).sum(1), rcond=None)
            cc = sol[:2]
            rad = float(np.sqrt(max(sol[2] + cc @ cc, 0.0)))
            if rad <= 2 * self.tol:
                continue
            ang = np.arctan2(uv[:, 1] - cc[1], uv[:, 0] - cc[0])
            around = len(np.unique(np.floor((ang + np.pi) / (np.pi / 18)))) / 36.0    # 10-degree sectors with rim
            centre = c0 + cc[0] * a + cc[1] * b
            if around < 0.6 or self.air(centre) < 0.3 * rad:
                continue
            openness = (1 - r["covered"]) * min(r["depth"] / rad, 1.0)
            score = float(np.pi * rad * rad * openness * around)
            keep = np.linspace(0, len(near) - 1, min(len(near), 24)).astype(int)
            pts = near[np.argsort(ang)][keep]
            out.append(Candidate(pts, centre, score, f"an opening {2000 * rad:.0f} mm across", (centre, n, rad),
                                 {"normal": n}))
        return out

    def long_axis(self) -> np.ndarray:
        return self.axes[0]


# --- the rules --------------------------------------------------------------------------------------------------

def _rule_flat(g: _Geometry) -> list[Candidate]:
    return [_flat_candidate(r, r["area"], "a flat face") for r in g.flat()]


def _rule_head_face(g: _Geometry) -> list[Candidate]:
    """A hammer's striking face: at the end of the long (handle) axis where the head spreads across it, a flat face
    whose normal lies along the head's own axis and which is outermost along that normal."""
    a1 = g.long_axis()
    t = (g.samples - g.centre) @ a1
    L = float(np.ptp(t))
    out = []
    ends = []
    for sign in (1.0, -1.0):
        head = g.samples[sign * t >= sign * (t.max() if sign > 0 else t.min()) - 0.2 * L]
        across = head - np.outer((head - head.mean(0)) @ a1, a1)
        spread = np.linalg.svd(across - across.mean(0), compute_uv=False)[0]
        ends.append((spread, sign, head))
    spread, sign, head = max(ends, key=lambda e: e[0])               # the head: the end that spreads most across
    across = head - np.outer(head @ a1, a1)
    hx = np.linalg.svd(across - across.mean(0), full_matrices=False)[2][0]   # the head's axis, across the handle
    for r in g.flat():
        n = r["normal"]
        end = t.max() if sign > 0 else -t.min()
        if abs(n @ hx) < np.cos(np.radians(30)) or sign * ((r["centroid"] - g.centre) @ a1) < end - 0.2 * L:
            continue                                                 # not across the handle, or not in the head
        reach = float(np.max(head @ n) - r["centroid"] @ n)
        if reach > max(3 * g.tol, 0.05 * float(np.ptp(across @ hx))):   # not the head's outermost surface that way
            continue
        out.append(_flat_candidate(r, r["area"], "a flat face at the head's end"))
    return out


def _rule_head_side(g: _Geometry) -> list[Candidate]:
    """A flat tool's head face (an open-end wrench's): a flat face across the thinnest axis at the end of the long
    axis that spreads most."""
    a1, a3 = g.axes[0], g.axes[2]
    t = (g.samples - g.centre) @ a1
    L = float(np.ptp(t))
    wide = []
    for sign in (1.0, -1.0):
        end = g.samples[sign * t >= sign * (t.max() if sign > 0 else t.min()) - 0.2 * L]
        wide.append((float(np.ptp(end @ g.axes[1])), sign))
    sign = max(wide)[1]
    return [_flat_candidate(r, r["area"], "a flat side of the head") for r in g.flat()
            if abs(r["normal"] @ a3) >= np.cos(np.radians(25)) and sign * ((r["centroid"] - g.centre) @ a1) > 0.2 * L]


def _rule_mouth(g: _Geometry) -> list[Candidate]:
    return g.mouth_rings()


def _support_regions(g: _Geometry) -> list[dict]:
    """Covered hull regions (the object could stand on them), opposite the best opening when it has one."""
    open_, supports = g.hull_regions()
    mouths = sorted(g.mouth_rings(), key=lambda c: -c.score)
    if mouths:                 # a recessed bottom (a foot ring) is partly open too: any region opposite the mouth
        up = mouths[0].extra["normal"]
        supports = [s for s in supports + open_ if s["normal"] @ up <= -np.cos(np.radians(30))]
    return supports


def _rule_support(g: _Geometry) -> list[Candidate]:
    """A bottom: the hull region the surface fills that lies opposite the opening (down when it stands); the points
    go on the surface it touches, so the region grows over the flat foot it stands on."""
    out = []
    for s in _support_regions(g):
        touch = s["hull_points"]
        depth = g._depth(touch, s["normal"])
        on = touch[depth <= 2 * g.tol]
        if len(on) < 3:
            continue
        pts = on[np.linspace(0, len(on) - 1, min(len(on), 60)).astype(int)]      # all round a foot ring
        out.append(Candidate(pts, s["centroid"], s["area"] * s["covered"], "the face it stands on",
                             support=(s["centroid"], s["normal"])))
    return out


def _rule_inner(g: _Geometry) -> list[Candidate]:
    """A cooking or serving surface: the largest flat region facing out of the opening (or, with no opening, away
    from what it stands on) whose normal ray leaves the object: the inside, not the underside."""
    mouths = sorted(g.mouth_rings(), key=lambda c: -c.score)
    if mouths:
        up = mouths[0].extra["normal"]
    else:
        _, supports = g.hull_regions()
        if not supports:
            return []
        up = -max(supports, key=lambda s: s["area"] * s["covered"])["normal"]
    out = []
    for r in g.flat():
        if r["normal"] @ up < np.cos(np.radians(30)) or not g.escapes(r["centroid"], r["normal"]):
            continue
        out.append(_flat_candidate(r, r["area"], "an inner flat surface"))
    return out


def _rule_cap(g: _Geometry) -> list[Candidate]:
    """A dispensing top: a flat end face along the long axis, at the end away from the face it stands on."""
    a1 = g.long_axis()
    t = (g.samples - g.centre) @ a1
    _, supports = g.hull_regions()
    base = max(supports, key=lambda s: s["area"] * s["covered"], default=None)
    out = []
    for r in g.flat():
        along = r["normal"] @ a1
        if abs(along) < np.cos(np.radians(30)):
            continue
        end = t.max() if along > 0 else -t.min()
        if np.sign(along) * ((r["centroid"] - g.centre) @ a1) < end - 3 * g.tol - 0.05 * np.ptp(t):
            continue
        if base is not None and r["normal"] @ base["normal"] > 0:
            continue
        out.append(_flat_candidate(r, r["area"], "an end face"))
    return out


def _rule_thin_end(g: _Geometry) -> list[Candidate]:
    """A tip: each end of the principal axis, scored by how thin the tool is there (a screwdriver's shaft against
    its handle, the closed jaws of pliers against their spread handles)."""
    a1 = g.long_axis()
    t = (g.samples - g.centre) @ a1
    L = float(np.ptp(t))
    out = []
    for sign in (1.0, -1.0):
        tip_t = t.max() if sign > 0 else t.min()
        end = g.samples[sign * (tip_t - t) <= 0.1 * L]
        across = end - np.outer((end - g.centre) @ a1, a1)
        thick = float(np.sqrt(np.mean(np.sum((across - across.mean(0)) ** 2, axis=1)))) + 1e-6
        far = g.samples[sign * (tip_t - t) <= max(g.tol, 0.01 * L)]
        out.append(Candidate(far[:8], far.mean(0), 1.0 / thick, f"the end {1000 * thick:.1f} mm thick (rms)"))
    return out


def _rule_spout(g: _Geometry) -> list[Candidate]:
    mouths = sorted(g.mouth_rings(), key=lambda c: -c.score)
    if not mouths:
        return []
    centre, n, _ = mouths[0].ring
    v = np.asarray(g.full.vertices)
    rim = v[np.abs((v - centre) @ n) <= 0.05 * g.size]
    radial = np.linalg.norm((rim - centre) - ((rim - centre) @ n)[:, None] * n, axis=1)
    tip = rim[int(np.argmax(radial))]
    return [Candidate(tip[None, :], tip, 1.0, "the rim point farthest from the opening's axis")]


def _rule_edge(g: _Geometry) -> list[Candidate]:
    """A cutting edge: the blade is the thin part of the tool (slices across the long axis thinner than half the
    thickest); of its two long sides, the edge is the one that is thinner just inside its boundary (the bevel)."""
    a1, a2, a3 = g.axes
    t = (g.samples - g.centre) @ a1
    bins = np.linspace(t.min(), t.max(), 41)
    k = np.clip(np.digitize(t, bins) - 1, 0, 39)
    thick = np.array([np.ptp(g.samples[k == i] @ a3) if np.sum(k == i) > 5 else 0.0 for i in range(40)])
    blade = np.nonzero((thick > 0) & (thick < 0.5 * thick.max()))[0]
    if len(blade) < 4:
        return []
    out = []
    for sign in (1.0, -1.0):
        pts, bevel = [], []
        for i in blade:
            s = g.samples[k == i]
            w = sign * (s @ a2)
            edge = s[w >= w.max() - 0.5 * g.tol]
            inside = s[(w >= w.max() - 3 * g.tol) & (w <= w.max() - g.tol)]
            pts.append(edge[np.argmax(sign * (edge @ a2))])
            if len(inside) > 2:
                bevel.append(np.ptp(inside @ a3))
        if not bevel:
            continue
        pts = np.asarray(pts)
        out.append(Candidate(pts, pts.mean(0), 1.0 / (float(np.median(bevel)) + 1e-5),
                             f"a long side of the blade {1000 * float(np.median(bevel)):.1f} mm thick near it"))
    return out


_RULES = {"head_face": _rule_head_face, "support": _rule_support, "mouth": _rule_mouth, "inner": _rule_inner,
          "cap": _rule_cap, "flat": _rule_flat, "head_side": _rule_head_side, "thin_end": _rule_thin_end,
          "spout": _rule_spout, "edge": _rule_edge}


# --- helpers ----------------------------------------------------------------------------------------------------

def _flat_candidate(r: dict, score: float, what: str) -> Candidate:
    pts = r["marks"]
    return Candidate(pts, r["centroid"], float(score), f"{what} of {r['area'] * 1e4:.1f} cm2")


def _flat_regions(tm, angle_deg: float, tol: float, size: float, min_area_frac: float = 0.002,
                  max_seeds: int = 400) -> list[dict]:
    """Flat regions of `tm`: from the flattest unassigned face, the faces connected to it that keep its normal
    within angle_deg and lie within tol of its plane (refitted once to the region). Each region: faces, area,
    area-weighted normal and centroid, and a few points on it spread over its extent."""
    n, c, a = tm.face_normals, tm.triangles_center, tm.area_faces
    M = len(n)
    adj = np.asarray(tm.face_adjacency)
    if len(adj) == 0:
        return []
    G = sparse.coo_matrix((np.ones(len(adj)), (adj[:, 0], adj[:, 1])), shape=(M, M)).tocsr()
    G = G + G.T
    # how flat each face's surroundings are: the mean angle to its neighbours without the sharpest (a face on the
    # border of a flat region has one sharp neighbour and is still a good seed)
    ang = np.asarray(tm.face_adjacency_angles)
    total_ang, sharpest, count, flattest = np.zeros(M), np.zeros(M), np.zeros(M), np.full(M, np.pi)
    for side in (0, 1):
        np.add.at(total_ang, adj[:, side], ang)
        np.maximum.at(sharpest, adj[:, side], ang)
        np.minimum.at(flattest, adj[:, side], ang)
        np.add.at(count, adj[:, side], 1)
    worst = np.where(count > 1, (total_ang - sharpest) / np.maximum(count - 1, 1), sharpest)
    cos = np.cos(np.radians(angle_deg))
    order = np.lexsort((-a, worst))
    order = order[flattest[order] <= np.radians(angle_deg)]      # a seed has a neighbour in its plane
    free = np.ones(M, bool)
    total = float(a.sum())
    out = []
    for seed in order[:max_seeds * 20]:
        if not free[seed]:
            continue
        max_seeds -= 1
        if max_seeds < 0:
            break
        region = _grow(G, n, c, free, seed, n[seed], c[seed], cos, tol)
        w = a[region]
        nn = (n[region] * w[:, None]).sum(0)
        if np.linalg.norm(nn) > 0:
            cen = (c[region] * w[:, None]).sum(0) / w.sum()
            region = _grow(G, n, c, free, seed, nn / np.linalg.norm(nn), cen, cos, tol)
        free[region] = False
        area = float(a[region].sum())
        if area < min_area_frac * total:
            continue
        w = a[region]
        nn = (n[region] * w[:, None]).sum(0)
        nn /= max(np.linalg.norm(nn), 1e-12)
        cen = (c[region] * w[:, None]).sum(0) / w.sum()
        out.append({"faces": region, "area": area, "normal": nn, "centroid": cen,
                    "marks": _marks(c[region], cen)})
    return out


def _grow(G, n, c, free, seed, n0, c0, cos, tol) -> np.ndarray:
    ok = free & (n @ n0 >= cos) & (np.abs((c - c0) @ n0) <= tol)
    ok[seed] = True
    idx = np.nonzero(ok)[0]
    pos = np.full(len(ok), -1)
    pos[idx] = np.arange(len(idx))
    sub = G[idx][:, idx]
    order = csgraph.breadth_first_order(sub, int(pos[seed]), directed=False, return_predecessors=False)
    return idx[order]


def _marks(centres: np.ndarray, cen: np.ndarray) -> np.ndarray:
    """Five face centres of a region: the one nearest its centroid and one out along each of its two axes."""
    if len(centres) <= 5:
        return centres
    d = centres - cen
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    picks = [int(np.argmin(np.linalg.norm(d, axis=1)))]
    for ax in vt[:2]:
        s = d @ ax
        for q in (0.25, 0.75):
            target = np.quantile(s, q)
            picks.append(int(np.argmin(np.abs(s - target) + 0.5 * np.abs(d @ np.cross(ax, vt[2])))))
    return centres[sorted(set(picks))]


def _area_samples(tm, faces: np.ndarray, k: int) -> np.ndarray:
    sub = trimesh.Trimesh(tm.vertices, tm.faces[faces], process=False)
    return np.asarray(trimesh.sample.sample_surface(sub, k, seed=0)[0], np.float64)


def _plane_axes(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    return a, np.cross(n, a)


def _decimated(tm):
    """The mesh for the search: as it is, or quadric-decimated to MAX_FACES (a 500k-face scan would make the flat
    region search slow; the chosen region is regrown on the full mesh from the marked points)."""
    if len(tm.faces) <= MAX_FACES:
        return tm
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(tm.vertices)),
                                  o3d.utility.Vector3iVector(np.asarray(tm.faces, np.int32)))
    m = m.simplify_quadric_decimation(MAX_FACES)
    out = trimesh.Trimesh(np.asarray(m.vertices), np.asarray(m.triangles), process=True)
    out.fix_normals()
    return out


__all__ = ["find_feature", "ROLES", "AMBIGUOUS_RATIO", "RULE_WORDS"]
