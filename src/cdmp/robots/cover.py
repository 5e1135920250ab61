"""Sphere covers that provably contain a link's collision geometry (the convex hull of its mesh).

**Criterion.** A union of balls is not convex, so having every hull vertex inside the union does
not put the hull inside it. We require instead that the hull's surface be triangulated (its faces
subdivided until no edge is longer than ``max_edge``) so that *every triangle lies inside one
ball*: a ball is convex, so a triangle whose three vertices are in it is in it, and the union of
the balls then contains the hull's whole surface.

**Why the surface is enough.** Let ``U`` be the union of a link's balls and ``H`` its hull, and
let an obstacle ``O`` (connected, or each of its connected parts) move continuously relative to
the link. If ``O`` never meets ``U`` and is disjoint from ``H`` at the start, it is disjoint from
``H`` at every time: to reach ``H`` it would first have to touch ``H``'s boundary, which lies in
``U``. (And ``O`` cannot contain ``H`` either, since then it would contain the balls' points on
the surface.) The same argument holds for two links of the arm, each with its own cover. So a
planner that keeps the balls clear and starts clear keeps the real geometry clear.

**Excess.** For a ball ``B(c, r)`` with ``c`` inside ``H`` at depth ``delta`` (distance to the
hull's boundary), ``B(c, delta)`` lies in ``H``, so every point of ``B(c, r)`` is within
``r - delta`` of ``H``: :func:`excess_bound` is a proved upper bound of how far the cover reaches
beyond the mesh. The generator (:func:`cover_hull`) picks the centres to make it small.
"""

from __future__ import annotations

import numpy as np

RADIUS_QUANTUM = 1e-4
"""Stored radii are rounded up to this (m), so the criterion survives the decimal file format."""


def hull_mesh(vertices):
    """Convex hull (a ``trimesh.Trimesh``) of points of shape (k, 3)."""
    import trimesh

    return trimesh.Trimesh(vertices=np.asarray(vertices, float)).convex_hull


def surface_triangles(hull, max_edge):
    """The hull's faces subdivided until no edge is longer than ``max_edge``.

    Returns
    -------
    array, shape (T, 3, 3)
        Triangle ``t``'s vertex ``v`` is ``[t, v]``.
    """
    import trimesh

    vertices, faces = trimesh.remesh.subdivide_to_size(hull.vertices, hull.faces, max_edge)
    return np.asarray(vertices, float)[np.asarray(faces)]


def triangle_reach(triangles, centers):
    """Largest distance from each centre to each triangle's vertices, shape (T, K): a triangle is
    in ball ``k`` iff ``reach[t, k] <= radii[k]``."""
    d = np.linalg.norm(triangles[:, None, :, :] - np.asarray(centers)[None, :, None, :], axis=-1)
    return d.max(axis=2)


def covering_ball(triangles, centers, radii):
    """Index of a ball that contains each triangle, or -1 where none does; shape (T,)."""
    inside = triangle_reach(triangles, centers) <= np.asarray(radii)[None, :]
    return np.where(inside.any(axis=1), inside.argmax(axis=1), -1)


def depth(hull, points):
    """Signed distance from points (n, 3) to the hull's boundary, positive inside; exact inside a
    convex polytope (the nearest boundary point is on the nearest face plane)."""
    normals = np.asarray(hull.face_normals)
    offsets = np.einsum("fi,fi->f", normals, np.asarray(hull.triangles_center))
    return (offsets[None, :] - np.asarray(points) @ normals.T).min(axis=1)


def excess_bound(hull, centers, radii):
    """Upper bound of the distance from any point of each ball to the hull, shape (K,).

    ``r - depth(c)`` for a centre inside (see the module docstring); for a centre outside,
    ``r + `` its distance to the nearest hull vertex (which bounds its distance to the hull).
    """
    centers = np.asarray(centers, float)
    dep = depth(hull, centers)
    nearest = np.linalg.norm(centers[:, None, :] - hull.vertices[None], axis=-1).min(axis=1)
    return np.where(dep >= 0, radii - dep, radii + nearest)


def _interior_points(hull, count, rng):
    lo, hi = hull.bounds
    pts = rng.uniform(lo, hi, size=(8 * count, 3))
    pts = pts[depth(hull, pts) > 0]
    return pts[:count] if len(pts) else hull.vertices.mean(axis=0, keepdims=True)


def _extreme_points(points):
    """The vertices of the points' convex hull: the farthest of the points from any centre is
    one of them, so they stand for all in a largest-distance computation."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return points[ConvexHull(points).vertices]
    except (QhullError, ValueError):
        return points


def _fit(hull, points, corner, k, rng, n_candidates=1500, rounds=6):
    """``k`` balls covering the triangles ``points[corner]`` (the subdivided surface's distinct
    vertices, shape (P, 3), and each triangle's three indices into them, shape (T, 3)): alternate
    choosing each group's best centre (smallest excess bound among interior candidates) and moving
    each triangle to the ball where it needs the least excess."""
    from scipy.cluster.vq import kmeans2

    cand = _interior_points(hull, n_candidates, rng)
    cand_depth, cand_square = depth(hull, cand), np.einsum("ci,ci->c", cand, cand)
    _, label = kmeans2(points[corner].mean(axis=1), k, seed=rng, minit="++")
    for _ in range(rounds):
        centers = []
        for g in np.unique(label):
            pts = _extreme_points(points[np.unique(corner[label == g])])
            # squared distances by one product; only the choice of centre rests on them (the radii
            # are measured below, as the criterion measures them)
            square = cand_square[:, None] - 2 * cand @ pts.T + np.einsum("pi,pi->p", pts, pts)[None, :]
            reach = np.sqrt(np.maximum(square.max(axis=1), 0))
            centers.append(cand[np.argmin(reach - cand_depth)])
        centers = np.array(centers)
        # triangle_reach's numbers, each vertex's distances taken once
        reach = np.linalg.norm(points[:, None, :] - centers[None], axis=-1)[corner].max(axis=1)
        label = np.argmin(reach - depth(hull, centers)[None, :], axis=1)
    used = np.unique(label)
    radii = np.array([reach[label == g, g].max() for g in used])
    radii = np.ceil((radii + 1e-9) / RADIUS_QUANTUM) * RADIUS_QUANTUM
    return centers[used], radii


def cover_hull(vertices, max_edge=0.01, max_spheres=8, target_excess=0.02, seed=0):
    """Sphere cover of the convex hull of ``vertices`` (k, 3) satisfying the module's criterion.

    The fewest spheres (up to ``max_spheres``) whose :func:`excess_bound` is at most
    ``target_excess`` (m), else the ``max_spheres`` cover with the smallest bound found.

    Returns
    -------
    centers : array, shape (K, 3)
    radii : array, shape (K,)
    """
    hull = hull_mesh(vertices)
    # the triangles share their vertices: each is measured once
    points, corner = np.unique(surface_triangles(hull, max_edge).reshape(-1, 3), axis=0, return_inverse=True)
    best = None
    for k in range(1, max_spheres + 1):
        centers, radii = _fit(hull, points, corner.reshape(-1, 3), k, np.random.default_rng(seed))
        worst = float(excess_bound(hull, centers, radii).max())
        if best is None or worst < best[0]:
            best = (worst, centers, radii)
        if worst <= target_excess:
            break
    return best[1], best[2]
