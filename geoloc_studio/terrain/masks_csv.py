"""Horizon masks as CSV rows ``id,azimuth_deg,horizon_deg,covered_m``, formatted by a numba kernel.

4000 points at 2 deg are 720,000 rows: formatting them with f-strings took longer than tracing
the rays. The kernel writes the digits of pre-rounded integers; the rounding is Python's own
(``f"{v:.3f}"``) for every value, so the bytes equal the f-string output: values within 1e-6 of
a rounding tie, where a float product could round the other way, are rounded by Python.
Imported only by the ``horizon`` command (it loads numba).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_JIT = {"cache": True}


def _rounded(values: np.ndarray, decimals: int) -> np.ndarray:
    """|values| * 10**decimals rounded as Python's ``f"{v:.{decimals}f}"`` rounds them, int64."""
    scaled = np.abs(values) * 10.0**decimals
    q = np.floor(scaled + 0.5)
    frac = scaled - np.floor(scaled)
    near_tie = np.flatnonzero(np.abs(frac - 0.5) < 1e-6)
    for i in near_tie:  # a handful of values: the exactly rounded decimal decides
        q[i] = float(f"{abs(float(values[i])):.{decimals}f}".replace(".", ""))
    return q.astype(np.int64)


@njit(**_JIT)
def _digits(buf, pos, q, decimals):
    """Write the integer ``q`` as ``int.frac`` with ``decimals`` digits after the point."""
    scale = 1
    for _ in range(decimals):
        scale *= 10
    ip, fp = q // scale, q % scale
    tmp = np.empty(20, np.uint8)
    k = 0
    while True:
        tmp[k] = 48 + ip % 10
        ip //= 10
        k += 1
        if ip == 0:
            break
    for m in range(k - 1, -1, -1):
        buf[pos] = tmp[m]
        pos += 1
    buf[pos] = 46  # "."
    pos += 1
    for m in range(decimals - 1, -1, -1):
        d = fp
        for _ in range(m):
            d //= 10
        buf[pos] = 48 + d % 10
        pos += 1
    return pos


@njit(**_JIT)
def _rows(ids, id_off, azs, az_off, n_az, h_q, h_neg, h_nan, c_q, out):
    pos = 0
    n = h_q.size
    for r in range(n):
        i, a = r // n_az, r % n_az
        for b in range(id_off[i], id_off[i + 1]):
            out[pos] = ids[b]
            pos += 1
        out[pos] = 44
        pos += 1
        for b in range(az_off[a], az_off[a + 1]):
            out[pos] = azs[b]
            pos += 1
        out[pos] = 44
        pos += 1
        if not h_nan[r]:
            if h_neg[r]:
                out[pos] = 45  # "-"
                pos += 1
            pos = _digits(out, pos, h_q[r], 3)
        out[pos] = 44
        pos += 1
        pos = _digits(out, pos, c_q[r], 2)
        out[pos] = 10
        pos += 1
    return pos


def _packed(strings: list[str]) -> tuple[np.ndarray, np.ndarray]:
    encoded = [s.encode("utf-8") for s in strings]
    offsets = np.zeros(len(encoded) + 1, np.int64)
    offsets[1:] = np.cumsum([len(e) for e in encoded])
    return np.frombuffer(b"".join(encoded), np.uint8), offsets


def masks_csv_bytes(ids: list[str], azimuths_deg: np.ndarray, horizon_deg: np.ndarray, covered_m: np.ndarray) -> bytes:
    """The CSV text (header included) of (n, a) masks: horizon to 0.001 deg (empty when nan),
    covered distance to 0.01 m; azimuths as ``f"{az:g}"``."""
    n, a = horizon_deg.shape
    h = horizon_deg.reshape(-1)
    c = np.asarray(covered_m, dtype=np.float64).reshape(-1)
    nan = np.isnan(h)
    h_q = _rounded(np.where(nan, 0.0, h), 3)
    c_q = _rounded(c, 2)
    id_bytes, id_off = _packed([str(i) for i in ids])
    az_bytes, az_off = _packed([f"{az:g}" for az in azimuths_deg])
    widest = [len(str(int(q.max()))) + 2 if q.size else 4 for q in (h_q, c_q)]  # digits, point, sign
    row_max = int(np.diff(id_off).max() + np.diff(az_off).max() + sum(widest) + 4)
    out = np.empty(n * a * row_max, np.uint8)
    end = _rows(id_bytes, id_off, az_bytes, az_off, a, h_q, np.signbit(h) & ~nan, nan, c_q, out)
    return b"id,azimuth_deg,horizon_deg,covered_m\n" + out[:end].tobytes()
