"""How much of a segment a map pack covers: keyframes within a distance of the route, the gaps,
and the map points per stretch of chainage."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

GRID_STEP_M = 0.5  # the route is checked every half metre


@dataclass
class Gap:
    start_m: float
    end_m: float

    @property
    def length_m(self) -> float:
        return self.end_m - self.start_m

    def to_dict(self) -> dict:
        return {"start_m": round(self.start_m, 2), "end_m": round(self.end_m, 2), "length_m": round(self.length_m, 2)}


@dataclass
class Coverage:
    radius_m: float
    share: float  # of the segment's chainage within radius_m of a keyframe
    covered_m: float
    gaps: list[Gap]
    keyframe_chainage_m: np.ndarray = field(repr=False)  # every keyframe, projected on the route
    keyframes_in_segment: int = 0
    mapped_start_m: float = float("nan")  # first / last keyframe chainage
    mapped_end_m: float = float("nan")

    @property
    def longest_gap_m(self) -> float:
        return max((g.length_m for g in self.gaps), default=0.0)


@dataclass
class Density:
    bin_m: float
    edges_m: np.ndarray  # (b+1,)
    points: np.ndarray  # (b,) map points whose route projection falls in each bin
    in_segment: np.ndarray  # (b,) bool: bin overlaps the segment
    total_points: int

    def stats(self) -> dict:
        inside = self.points[self.in_segment]
        if not len(inside):
            return {"min": None, "median": None, "max": None, "sparsest_bin_m": None}
        k = int(np.flatnonzero(self.in_segment)[np.argmin(inside)])
        return {"min": int(inside.min()), "median": float(np.median(inside)), "max": int(inside.max()),
                "sparsest_bin_m": [float(self.edges_m[k]), float(self.edges_m[k + 1])]}


def route_grid(route_xy_m: np.ndarray, route_chainage_m: np.ndarray, start_m: float, end_m: float,
               step_m: float = GRID_STEP_M) -> tuple[np.ndarray, np.ndarray]:
    """Chainage values every ``step_m`` over [start_m, end_m] (both ends included) and their (n,2) points."""
    n = max(int(np.ceil((end_m - start_m) / step_m - 1e-9)), 1)
    s = np.linspace(start_m, end_m, n + 1)
    xy = np.column_stack([np.interp(s, route_chainage_m, route_xy_m[:, 0]), np.interp(s, route_chainage_m, route_xy_m[:, 1])])
    return s, xy


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of True in ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1))


def keyframe_coverage(keyframe_xy_m: np.ndarray, route_xy_m: np.ndarray, route_chainage_m: np.ndarray,
                      start_m: float, end_m: float, radius_m: float) -> Coverage:
    """Share of [start_m, end_m] whose route point lies within ``radius_m`` of a keyframe centre
    (horizontal distance), and the uncovered stretches."""
    from scipy.spatial import cKDTree

    from geoloc_studio.route.geometry import project_onto_route

    s, xy = route_grid(route_xy_m, route_chainage_m, start_m, end_m)
    kf = np.asarray(keyframe_xy_m, float).reshape(-1, 2)
    if len(kf):
        d, _ = cKDTree(kf).query(xy)
        kf_ch = project_onto_route(kf, route_xy_m, route_chainage_m).chainage_m
    else:
        d, kf_ch = np.full(len(s), np.inf), np.zeros(0)
    covered = d <= radius_m
    return _coverage(s, covered, radius_m, kf_ch, start_m, end_m)


def chainage_coverage(chainage_m: np.ndarray, start_m: float, end_m: float, radius_m: float) -> Coverage:
    """Like :func:`keyframe_coverage` for positions already given as chainage (e.g. tried frames)."""
    s = route_grid(np.zeros((2, 2)), np.array([0.0, 1.0]), start_m, end_m)[0]
    c = np.sort(np.asarray(chainage_m, float)[np.isfinite(chainage_m)])
    if len(c):
        i = np.clip(np.searchsorted(c, s), 1, len(c) - 1) if len(c) > 1 else np.zeros(len(s), int)
        d = np.minimum(np.abs(s - c[np.maximum(i - 1, 0)]), np.abs(s - c[i]))
    else:
        d = np.full(len(s), np.inf)
    return _coverage(s, d <= radius_m, radius_m, c, start_m, end_m)


def _coverage(s: np.ndarray, covered: np.ndarray, radius_m: float, kf_ch: np.ndarray, start_m: float,
              end_m: float) -> Coverage:
    step = s[1] - s[0] if len(s) > 1 else 0.0
    gaps = []
    for a, b in runs(~covered):
        # a gap runs from the last covered grid point before it to the first after it
        gaps.append(Gap(float(s[a - 1]) if a > 0 else float(s[0]), float(s[b + 1]) if b + 1 < len(s) else float(s[-1])))
    # each grid point stands for the half steps either side of it (the ends for half a step)
    weight = np.full(len(s), step)
    if len(s) > 1:
        weight[0] = weight[-1] = step / 2
    length = end_m - start_m
    covered_m = float(weight[covered].sum()) if len(s) > 1 else (length if covered.all() else 0.0)
    inside = (kf_ch >= start_m) & (kf_ch <= end_m)
    return Coverage(radius_m, covered_m / length if length > 0 else float(covered.all()), covered_m, gaps, kf_ch,
                    int(inside.sum()), float(kf_ch.min()) if len(kf_ch) else float("nan"),
                    float(kf_ch.max()) if len(kf_ch) else float("nan"))


def point_density(points_xy_m: np.ndarray, route_xy_m: np.ndarray, route_chainage_m: np.ndarray, start_m: float,
                  end_m: float, window_m: tuple[float, float], bin_m: float) -> Density:
    """Map points per ``bin_m`` of chainage over ``window_m`` (bins on multiples of ``bin_m``),
    each point counted at its projection onto the route."""
    from geoloc_studio.route.geometry import project_onto_route

    lo = np.floor(window_m[0] / bin_m) * bin_m
    hi = np.ceil(window_m[1] / bin_m) * bin_m
    edges = np.arange(lo, hi + bin_m / 2, bin_m)
    if len(edges) < 2:
        edges = np.array([lo, lo + bin_m])
    p = np.asarray(points_xy_m, float).reshape(-1, 2)
    ch = project_onto_route(p, route_xy_m, route_chainage_m).chainage_m if len(p) else np.zeros(0)
    counts, _ = np.histogram(ch, edges)
    in_seg = (edges[1:] > start_m) & (edges[:-1] < end_m)
    return Density(bin_m, edges, counts, in_seg, int(len(p)))
