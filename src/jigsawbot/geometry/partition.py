"""Exact convex partition of a piece outline, and its extrusion into convex prisms.

MuJoCo collides every mesh as its convex hull, so a piece must be built from convex
parts for its tabs and blanks to exist physically. The parts are an exact partition of
the polygonal outline: a constrained Delaunay triangulation (shapely/GEOS), then the
Hertel-Mehlhorn merge, which removes diagonals while both polygons they separate stay
convex and so leaves at most four times the optimal number of parts. Neither shapely nor
scipy offers a convex decomposition of a polygon with holes-free concave outlines, which
is why the merge is written here.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon

_EPS = 1e-12


def _is_convex(ring: list[np.ndarray]) -> bool:
    n = len(ring)
    for i in range(n):
        a, b, c = ring[i - 1], ring[i], ring[(i + 1) % n]
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        if cross < -_EPS:
            return False
    return True


def convex_partition(outline: Polygon) -> list[Polygon]:
    """Split `outline` into convex polygons whose union is exactly `outline`."""
    outline = shapely.orient_polygons(outline)
    coords = np.asarray(outline.exterior.coords)[:-1]
    index = {tuple(p): i for i, p in enumerate(coords)}
    tris = shapely.get_parts(shapely.constrained_delaunay_triangles(outline))
    parts: list[list[int]] = []
    for tri in tris:
        ring = [index[tuple(p)] for p in np.asarray(shapely.orient_polygons(tri).exterior.coords)[:-1]]
        parts.append(ring)

    def edges(ring):
        return [(ring[i], ring[(i + 1) % len(ring)]) for i in range(len(ring))]

    # Longest diagonals first: removing them tends to leave fewer, fatter parts.
    merged = True
    while merged:
        merged = False
        owner: dict[tuple[int, int], int] = {}
        for k, ring in enumerate(parts):
            for e in edges(ring):
                owner[e] = k
        diagonals = [(u, v) for (u, v) in owner if (v, u) in owner and u < v]
        diagonals.sort(key=lambda e: -np.linalg.norm(coords[e[0]] - coords[e[1]]))
        for u, v in diagonals:
            ka, kb = owner[(u, v)], owner[(v, u)]
            a, b = parts[ka], parts[kb]
            # a holds u->v, b holds v->u; join a (from v round to u) with b (from u round to v).
            ia, ib = a.index(v), b.index(u)
            a_path = a[ia:] + a[:ia]  # starts at v, ends at u
            b_path = b[ib:] + b[:ib]  # starts at u, ends at v
            ring = a_path + b_path[1:-1]
            if _is_convex([coords[i] for i in ring]):
                parts[ka] = ring
                parts[kb] = []
                parts = [p for p in parts if p]
                merged = True
                break
    return [Polygon(coords[ring]) for ring in parts]


def prism(part: Polygon, thickness: float) -> tuple[np.ndarray, np.ndarray]:
    """A convex polygon extruded from z = 0 to z = `thickness`: (vertices (2n, 3), faces (m, 3))."""
    pts = np.asarray(shapely.orient_polygons(part).exterior.coords)[:-1]
    n = len(pts)
    verts = np.vstack([np.c_[pts, np.zeros(n)], np.c_[pts, np.full(n, thickness)]])
    faces = []
    for i in range(1, n - 1):
        faces.append((0, i + 1, i))  # bottom, facing down
        faces.append((n, n + i, n + i + 1))  # top, facing up
    for i in range(n):
        j = (i + 1) % n
        faces.append((i, j, n + j))
        faces.append((i, n + j, n + i))
    return verts, np.asarray(faces, dtype=int)


def solid_prism(outline: Polygon, thickness: float) -> tuple[np.ndarray, np.ndarray]:
    """Any simple polygon (convex or not, no holes) extruded from z = 0 to `thickness`,
    as one closed triangle mesh: (vertices (2n, 3), faces (m, 3)). The caps are
    shapely's constrained Delaunay triangulation of the outline; for drawing a piece in
    one mesh (collision needs `convex_partition` and `prism`)."""
    ring = shapely.orient_polygons(outline).exterior
    pts = np.asarray(ring.coords)[:-1]
    n = len(pts)
    index = {tuple(np.round(p, 12)): i for i, p in enumerate(pts)}
    verts = np.vstack([np.c_[pts, np.zeros(n)], np.c_[pts, np.full(n, thickness)]])
    faces = []
    for tri in shapely.get_parts(shapely.constrained_delaunay_triangles(outline)):
        ids = [index[tuple(np.round(p, 12))] for p in np.asarray(tri.exterior.coords)[:-1]]
        a, b, c = pts[ids[0]], pts[ids[1]], pts[ids[2]]
        if (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) < 0:
            ids = ids[::-1]  # counter-clockwise seen from above
        faces.append((ids[0], ids[2], ids[1]))  # bottom, facing down
        faces.append((n + ids[0], n + ids[1], n + ids[2]))  # top, facing up
    for i in range(n):
        j = (i + 1) % n
        faces.append((i, j, n + j))
        faces.append((i, n + j, n + i))
    return verts, np.asarray(faces, dtype=int)
