"""The ShadowHand's point-set rules: hand-made, by its body names and capsule axes (tests in
tests/test_hand.py). Its description names them (``point_rules``); every other hand follows the generic
rules of :class:`evograsp.hand.description.PointRules`.

* **surface**: ``n`` points, min(128, n / 8) of them on the forearm's convex mesh, the rest over the
  capsules and boxes by area (at least 8 a geom);
* **contact candidates**: a 3 × 3 palmar patch on each finger capsule, one more on each distal pad, a 4 × 4
  grid on the palm box's palmar face (156 in all);
* **keypoints**: the centre and the distal end of each finger capsule's axis (30), paired across fingers;
* **fingers**: by the body name's prefix (``ff``, ``mf``, ``rf``, ``lf``, ``th``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evograsp.hand.description import PointRules, PointSets
from evograsp.hand.geometry import BOX, CAPSULE, MESH, Geom, collision_geoms, sample_geom

#: the ShadowHand's fingers, by the prefix of their bodies' names (``robot0:ffproximal``, …)
FINGERS = ("ff", "mf", "rf", "lf", "th")


def finger_of(body_name: str) -> str | None:
    """Which finger a body belongs to (``lfmetacarpal`` is the little finger's); None: palm, wrist or forearm."""
    short = body_name.split(":")[-1]
    if short.startswith("lfmetacarpal"):
        return "lf"
    for f in FINGERS:
        if short.startswith(f):
            return f
    return None


def sample_surface(geoms: list[Geom], n: int, seed: int, n_forearm: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` points with outward normals on the collision surface: ``n_forearm`` of them on the forearm
    (a large convex mesh that would otherwise take most of the points), the rest spread over the
    other geoms in proportion to their area, each geom getting at least 8.

    Returns body index (n,), points (n, 3) and normals (n, 3), in body frames.
    """
    rng = np.random.default_rng(seed)
    forearm = [g for g in geoms if g.type == MESH]
    rest = [g for g in geoms if g.type != MESH]
    areas = np.array([g.area() for g in rest])
    n_rest = n - (n_forearm if forearm else 0)
    counts = np.maximum(8, np.floor(areas / areas.sum() * n_rest)).astype(int)
    while counts.sum() > n_rest:
        counts[np.argmax(counts)] -= 1
    counts[np.argmax(areas)] += n_rest - counts.sum()
    plan = list(zip(rest, counts)) + ([(forearm[0], n_forearm)] if forearm else [])
    bodies, pts, nrms = [], [], []
    for g, k in plan:
        p, nr = sample_geom(g, int(k), rng)
        bodies.append(np.full(int(k), g.body))
        pts.append(g.to_body(p))
        nrms.append(g.dir_to_body(nr))
    return np.concatenate(bodies), np.concatenate(pts), np.concatenate(nrms)


def _palmar_dir(g: Geom, body_name: str) -> tuple[np.ndarray, np.ndarray]:
    """(palmar direction, sideways direction) in the geom frame of a finger capsule.

    Fingers flex about +x, curling towards -y; the thumb's distal joints flex about +y, curling towards -x.
    """
    to_geom = g.rot.T
    if finger_of(body_name) == "th":
        return to_geom @ np.array([-1.0, 0, 0]), to_geom @ np.array([0, 1.0, 0])
    return to_geom @ np.array([0, -1.0, 0]), to_geom @ np.array([1.0, 0, 0])


def contact_candidates(geoms: list[Geom], body_names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Fixed palmar contact candidates for SPF: on each finger capsule a 3 × 3 patch on the palmar side
    (±35° around the palmar direction, at -h/2, 0, +h/2 along the axis), one more on the distal pads
    towards the tip, and a 4 × 4 grid on the palm's palmar face. Returns body index (C,) and points (C, 3)."""
    bodies, pts = [], []
    for g in geoms:
        name = body_names[g.body]
        if g.type == CAPSULE and finger_of(name) is not None:
            r, h = g.size[0], g.size[1]
            palm, side = _palmar_dir(g, name)
            axis = np.array([0, 0, 1.0])
            for zf in (-0.5, 0.0, 0.5):
                for phi in np.deg2rad([-35.0, 0.0, 35.0]):
                    d = np.cos(phi) * palm + np.sin(phi) * side
                    pts.append(g.to_body(r * d + zf * h * axis))
                    bodies.append(g.body)
            if name.endswith("distal"):
                d = np.cos(np.pi / 4) * palm + np.sin(np.pi / 4) * axis
                pts.append(g.to_body(h * axis + r * d))
                bodies.append(g.body)
        elif g.type == BOX and g.name.endswith("C_palm0"):
            sx, sy, sz = g.size
            for x in np.linspace(-0.75, 0.75, 4):
                for z in np.linspace(-0.75, 0.75, 4):
                    pts.append(g.to_body(np.array([x * sx, -sy, z * sz])))
                    bodies.append(g.body)
    return np.array(bodies), np.array(pts)


def keypoints(geoms: list[Geom], body_names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Self-penetration keypoints: the centre and the distal end of each finger capsule's axis.

    Returns body index (K,), points (K, 3) and a (K, K) boolean mask of the pairs SRF compares
    (keypoints on different fingers, each pair once)."""
    bodies, pts, finger = [], [], []
    for g in geoms:
        f = finger_of(body_names[g.body])
        if g.type != CAPSULE or f is None:
            continue
        for z in (0.0, g.size[1]):
            pts.append(g.to_body(np.array([0, 0, z])))
            bodies.append(g.body)
            finger.append(FINGERS.index(f))
    finger = np.array(finger)
    mask = (finger[:, None] != finger[None, :]) & np.triu(np.ones((len(finger),) * 2, bool), 1)
    return np.array(bodies), np.array(pts), mask


@dataclass(frozen=True)
class ShadowPointRules(PointRules):
    """The ShadowHand's sets (module docstring): its collision meshes are used as they are (the forearm's is
    convex already), not replaced by their hulls."""

    def fingers(self, body_names, parent):
        return tuple(finger_of(n) for n in body_names)

    def point_sets(self, desc, model, tree, n_surface, seed):
        index = {model.body(n).id: i for i, n in enumerate(tree.body_names)}
        geoms = collision_geoms(model, index)
        surface = sample_surface(geoms, n_surface, seed, n_forearm=min(128, n_surface // 8))
        # MuJoCo stores geoms grouped by body, so the keypoints come sorted by body and the pair mask holds.
        return PointSets(geoms, surface, contact_candidates(geoms, tree.body_names), keypoints(geoms, tree.body_names))
