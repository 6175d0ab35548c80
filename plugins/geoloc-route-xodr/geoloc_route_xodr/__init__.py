"""Routes from ASAM OpenDRIVE road reference lines (planView geometries), georeferenced by the header."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from pyproj import CRS

STEP_M = 0.5


class XodrError(ValueError):
    pass


def _f(el, name: str, default: float | None = None) -> float:
    v = el.get(name)
    if v is None:
        if default is None:
            raise XodrError(f"<{el.tag}> lacks the attribute {name!r}")
        return default
    return float(v)


def _local(kind: ET.Element, length: float, n: int) -> np.ndarray:
    """(n, 2) points (u along the start heading, v to its left) at n arc-length stations of one geometry."""
    s = np.linspace(0.0, length, n)
    tag = kind.tag
    if tag == "line":
        return np.column_stack([s, np.zeros_like(s)])
    if tag == "arc":
        k = _f(kind, "curvature")
        if abs(k) < 1e-12:
            return np.column_stack([s, np.zeros_like(s)])
        return np.column_stack([np.sin(k * s) / k, (1.0 - np.cos(k * s)) / k])
    if tag == "spiral":
        k0, k1 = _f(kind, "curvStart"), _f(kind, "curvEnd")
        fine = np.linspace(0.0, length, max(2, int(length / 0.01) + 1))  # 1 cm steps: < 1 mm error
        theta = k0 * fine + (k1 - k0) / (2.0 * length) * fine**2 if length > 0 else fine * 0
        du, dv = np.cos(theta), np.sin(theta)
        ds = np.diff(fine)
        u = np.concatenate([[0.0], np.cumsum((du[1:] + du[:-1]) / 2 * ds)])
        v = np.concatenate([[0.0], np.cumsum((dv[1:] + dv[:-1]) / 2 * ds)])
        return np.column_stack([np.interp(s, fine, u), np.interp(s, fine, v)])
    if tag == "poly3":
        a, b, c, d = (_f(kind, k, 0.0) for k in "abcd")
        uu = np.linspace(0.0, 1.0, 4001)  # u runs along the start heading; arc length found numerically
        u_dense = uu * length * 2.0
        vv = a + b * u_dense + c * u_dense**2 + d * u_dense**3
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(u_dense), np.diff(vv)))])
        return np.column_stack([np.interp(s, arc, u_dense), np.interp(s, arc, vv)])
    if tag == "paramPoly3":
        p_max = length if kind.get("pRange", "normalized") == "arcLength" else 1.0
        p = np.linspace(0.0, p_max, max(n * 4, 400))
        coef = {k: _f(kind, k, 0.0) for k in ("aU", "bU", "cU", "dU", "aV", "bV", "cV", "dV")}
        u = coef["aU"] + coef["bU"] * p + coef["cU"] * p**2 + coef["dU"] * p**3
        v = coef["aV"] + coef["bV"] * p + coef["cV"] * p**2 + coef["dV"] * p**3
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(u), np.diff(v)))])
        return np.column_stack([np.interp(s * arc[-1] / max(length, 1e-12), arc, u),
                                np.interp(s * arc[-1] / max(length, 1e-12), arc, v)])
    raise XodrError(f"unknown planView geometry <{tag}>")


def reference_line(road: ET.Element) -> np.ndarray:
    """(k, 2) points of a road's reference line in the map frame, every ~0.5 m."""
    parts = []
    plan = road.find("planView")
    if plan is None:
        raise XodrError(f"road {road.get('id')} has no <planView>")
    for g in plan.findall("geometry"):
        kind = next(iter(g), None)
        if kind is None:
            raise XodrError(f"road {road.get('id')}: <geometry s={g.get('s')}> has no shape")
        length = _f(g, "length")
        if length <= 0:
            continue
        local = _local(kind, length, max(2, int(math.ceil(length / STEP_M)) + 1))
        h = _f(g, "hdg")
        c, s = math.cos(h), math.sin(h)
        parts.append(np.column_stack([_f(g, "x") + c * local[:, 0] - s * local[:, 1],
                                      _f(g, "y") + s * local[:, 0] + c * local[:, 1]]))
    if not parts:
        raise XodrError(f"road {road.get('id')} has no geometry of positive length")
    return np.vstack([parts[0]] + [p[1:] for p in parts[1:]])


def _crs(root: ET.Element) -> tuple[CRS, tuple[float, float]]:
    header = root.find("header")
    geo = header.find("geoReference") if header is not None else None
    text = (geo.text or "").strip() if geo is not None else ""
    if not text:
        raise XodrError("the header has no <geoReference>: the map's coordinates are local and cannot be placed")
    offset = header.find("offset")
    shift = (float(offset.get("x", 0)), float(offset.get("y", 0))) if offset is not None else (0.0, 0.0)
    return CRS.from_user_input(text), shift


def read_xodr(path: Path, layer: str | None = None) -> tuple[list[np.ndarray], CRS]:
    """(parts, crs) for geoloc-studio: the reference line of road ``layer`` (id or name), or of every road."""
    from geoloc_studio.errors import InputError

    try:
        root = ET.parse(path).getroot()
        crs, (dx, dy) = _crs(root)
        roads = root.findall("road")
        if layer is not None:
            roads = [r for r in roads if layer in (r.get("id"), r.get("name"))]
            if not roads:
                known = ", ".join(f"{r.get('id')} ({r.get('name', '')})" for r in root.findall("road")[:20])
                raise XodrError(f"no road with id or name {layer!r}; roads: {known}")
        if not roads:
            raise XodrError("no <road> elements")
        return [reference_line(r) + np.array([dx, dy]) for r in roads], crs
    except ET.ParseError as exc:
        raise InputError(f"{path}: not valid OpenDRIVE XML ({exc})", path) from None
    except (XodrError, ValueError) as exc:
        raise InputError(f"{path}: {exc}", path) from None
