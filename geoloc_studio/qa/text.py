"""Wording shared by the HTML and Markdown renderings: the cells of the summary table and the
per-drive confusion table, so both say exactly the same."""

from __future__ import annotations

import math

SUMMARY_HEADER = ["segment", "chainage (m)", "map pack", "mapped (m)", "coverage", "longest gap", "points / 10 m",
                  "MB / 100 m", "relocalised", "error (median / p95)", "verdict"]


def num(v, fmt: str = ".1f", none: str = "–") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return format(v, fmt)


def pack_state(seg) -> str:
    p = seg.pack
    if p.valid:
        return "ok" if p.matches_segment else "ok (other extent)"
    return "missing" if not p.present or (p.error or "").startswith("no map pack") else "invalid"


def error_cell(seg) -> str:
    r = seg.reloc
    if r.status != "ok":
        return "–"
    if not r.errors:
        return "no usable reference"
    med = r.errors.get("median_m", r.errors.get("median_h_m"))
    p95 = r.errors.get("p95_m", r.errors.get("p95_h_m"))
    kind = "" if "median_m" in r.errors else " (horiz.)"
    return f"{med:.3f} / {p95:.3f} m{kind}"


def reloc_cell(seg) -> str:
    r = seg.reloc
    if r.status != "ok":
        return {"missing": "not run", "stale": "stale run", "own-drive": "own drive only"}.get(r.status, r.status)
    return f"{r.relocalised}/{r.tried} ({r.success_rate:.0%}) {r.drive}"


def summary_row(seg) -> list[str]:
    c, d, p = seg.coverage, seg.density, seg.pack
    mapped = seg.to_dict()["mapped_in_segment_m"]
    ds = d.stats() if d is not None else {}
    return [
        seg.id, f"{seg.start_m:g}–{seg.end_m:g} ({seg.length_m:g})", pack_state(seg),
        f"{num(mapped, '.0f')} of {seg.length_m:g}" if mapped is not None else "–",
        f"{c.share:.1%}" if c is not None else "–",
        f"{c.longest_gap_m:.1f} m" if c is not None else "–",
        f"{ds['min']} min, {ds['median']:.0f} median" if ds.get("min") is not None else "–",
        num(p.bytes_per_100m / 1e6 if p.bytes_per_100m else None, ".2f"),
        reloc_cell(seg), error_cell(seg), seg.verdict,
    ]


CONFUSION_ROWS = (("forecast_denied", "forecast denied"), ("forecast_unknown", "forecast unknown (not in agreement)"),
                  ("forecast_gnss", "forecast GNSS"))


def confusion_rows(conf: dict) -> list[list[str]]:
    return [[label, str(conf[key]["drive_bad"]), str(conf[key]["drive_good"])] for key, label in CONFUSION_ROWS
            if key in conf]


def agreement_text(c) -> str:
    """``agreement 91.2% over 40 samples (3 forecast unknown left out)`` of a compared drive."""
    value = "–" if c.agreement is None else f"{c.agreement:.1%}"
    known = c.samples_compared - c.samples_unknown
    tail = f" ({c.samples_unknown} forecast unknown left out)" if c.samples_unknown else ""
    return f"agreement {value} over {known} samples{tail}"


def confusion_summary(c) -> str:
    """The one-line forecast-against-drive summary of the CLI and the app."""
    cf = c.confusion
    cells = ", ".join(f"{name} x {col} {cf[key][f'drive_{col}']}" for key, name in
                      (("forecast_denied", "denied"), ("forecast_unknown", "unknown"), ("forecast_gnss", "GNSS"))
                      for col in ("bad", "good"))
    return f"forecast vs drive {c.drive}: {agreement_text(c)} ({cells})"


STRETCH_HEADER = ["stretch", "mode", "chainage (m)", "samples", "forecast denied", "forecast unknown", "drive bad",
                  "agreement"]


def stretch_row(st: dict) -> list[str]:
    def pct(v):
        return "–" if v is None else f"{v:.0%}"
    return [st["id"], st["mode"], f"{st['start_m']:.0f}–{st['end_m']:.0f}", str(st["samples"]),
            pct(st["forecast_denied_share"]), pct(st.get("forecast_unknown_share")), pct(st["drive_bad_share"]),
            pct(st["agreement"])]
