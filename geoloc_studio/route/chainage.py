"""Where along the route a person means: ``1250``, ``1250 m``, ``1.25km``, ``1,250`` -> metres."""

from __future__ import annotations

import math
import re

from geoloc_studio.errors import GeolocError

_CHAINAGE = re.compile(r"^\s*([0-9][0-9,_]*(?:\.[0-9]*)?|\.[0-9]+)\s*(m|km)?\s*$", re.IGNORECASE)


def parse_chainage_m(text: str, route_length_m: float | None = None) -> float:
    """Metres along the route from ``text`` (a number of metres, or with ``m`` / ``km``).

    Raises :class:`GeolocError` saying what is wrong: not a distance, or beyond the route's end
    when ``route_length_m`` is given (the end itself is allowed).
    """
    m = _CHAINAGE.match(str(text))
    if m is None:
        raise GeolocError(f"{text.strip()!r} is not a chainage: give metres (1250, 1250 m) or kilometres (1.25km)")
    value = float(m.group(1).replace(",", "").replace("_", "")) * (1000.0 if (m.group(2) or "").lower() == "km" else 1.0)
    if not math.isfinite(value):
        raise GeolocError(f"{text.strip()!r} is not a chainage")
    if route_length_m is not None and value > route_length_m + 1e-6:
        raise GeolocError(f"{_show(value)} is past the route's end: the route is {_show(route_length_m)} long")
    return value


def _show(metres: float) -> str:
    return f"{metres:,.0f} m" if metres < 10_000 else f"{metres / 1000:,.2f} km"
