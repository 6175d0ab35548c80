"""The QA report as Markdown for merge requests: the same tables as the HTML, the pictures as
one-line text strips (one character per stretch of chainage)."""

from __future__ import annotations

import numpy as np

from geoloc_studio.qa.text import (
    STRETCH_HEADER,
    SUMMARY_HEADER,
    agreement_text,
    confusion_rows,
    num,
    stretch_row,
    summary_row,
)

STRIP_CHARS = 80


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    def cell(v) -> str:
        return str(v).replace("|", "\\|")
    return ["| " + " | ".join(map(cell, header)) + " |", "|" + "---|" * len(header),
            *("| " + " | ".join(map(cell, r)) + " |" for r in rows), ""]


def text_strip(start_m: float, end_m: float, chainage_m: np.ndarray, value: np.ndarray, chars: dict) -> str:
    """One character per (end - start) / STRIP_CHARS metres: the worst value in that stretch
    (``chars`` maps the values from best to worst, e.g. False/True; " " where nothing lies)."""
    step = (end_m - start_m) / STRIP_CHARS if end_m > start_m else 1.0
    out = []
    c, v = np.asarray(chainage_m, float), np.asarray(value)
    order = list(chars)
    for k in range(STRIP_CHARS):
        sel = (c >= start_m + k * step) & (c < start_m + (k + 1) * step + (1e-9 if k == STRIP_CHARS - 1 else 0))
        out.append(" " if not sel.any() else chars[order[max(order.index(x) for x in set(v[sel].tolist()))]])
    return "".join(out)


def _scale(lo: float, hi: float) -> str:
    left, right = f"{lo:g}", f"{hi:.0f} m"
    return " " * 12 + left + " " * (STRIP_CHARS - len(left) - len(right)) + right


def render_markdown(report) -> str:
    cfg = report.config
    lines = [f"# QA report: {report.project} — **{report.verdict}**", "",
             f"{report.created_utc} · route {report.route_length_m:.0f} m · {len(report.segments)} visual segment(s) "
             f"from the {report.segments_source}", ""]
    lines += [f"- **{r}**" for r in report.reasons] + ([""] if report.reasons else [])
    lines += [f"> {w}" for w in report.warnings] + ([""] if report.warnings else [])
    if report.segments:
        lines += _table(SUMMARY_HEADER, [summary_row(s) for s in report.segments])
    else:
        lines += ["No visual segments: nothing needs a visual map.", ""]
    for seg in report.segments:
        lines += [f"## {seg.id} ({seg.start_m:g}–{seg.end_m:g} m): {seg.verdict}", ""]
        bullets = [f"- **{r}**" for r in seg.reasons] + [f"- {n}" for n in seg.notes]
        lines += bullets + ([""] if bullets else [])
        p, c, d, r = seg.pack, seg.coverage, seg.density, seg.reloc
        lo, hi = seg.start_m - seg.margin_m, seg.end_m + seg.margin_m
        if p.valid:
            lines += [f"Map pack `{p.path}`: checksums verified; {p.points} points, {p.keyframes} keyframes, "
                      f"{p.bytes_total / 1e6:.2f} MB = {num(p.bytes_per_100m / 1e6 if p.bytes_per_100m else None, '.3f')} "
                      f"MB per 100 m ({num(p.vs_servcity, '.3f')} x the first paper's {cfg.servcity_mb_per_100m:g} MB, "
                      f"{num(p.vs_vpcm, '.2f')} x the VPCM paper's {cfg.vpcm_mb_per_100m:g} MB).", ""]
        else:
            lines += [f"Map pack: {p.error}", ""]
        strips = []
        if c is not None:
            grid = np.arange(seg.start_m, seg.end_m + 1e-9, 0.5)
            gap = np.zeros(len(grid), bool)
            for g in c.gaps:
                gap |= (grid > g.start_m) & (grid < g.end_m)
            strips.append(("coverage", text_strip(lo, hi, grid, gap, {False: "█", True: "·"})))
            lines += [f"Coverage {c.share:.1%} within {c.radius_m:g} m of a keyframe; gaps: " +
                      (", ".join(f"{g.start_m:.1f}–{g.end_m:.1f} m" for g in c.gaps) or "none") + ".", ""]
        if d is not None:
            s = d.stats()
            if s["min"] is not None:
                lines += [f"Points per {d.bin_m:g} m inside the segment: min {s['min']}, median {s['median']:.0f}, "
                          f"max {s['max']}.", ""]
        if r.status == "ok":
            e = r.errors
            err = ("no usable reference: " + r.reference["note"].split(": ", 1)[-1]) if not e else (
                f"error median {e.get('median_m', e.get('median_h_m')):.3f} m, 95th percentile "
                f"{e.get('p95_m', e.get('p95_h_m')):.3f} m ({r.reference['note']})")
            lines += [f"Relocalisation of drive `{r.drive}`: {r.relocalised}/{r.tried} frames ({r.success_rate:.1%}); "
                      f"{err}; longest lost stretch {r.longest_failed_m:.1f} m.", ""]
            f = r.frames
            strips.append(("frames", text_strip(lo, hi, f["chainage_m"], ~np.asarray(f["success"], bool),
                                                     {False: "█", True: "x"})))
        else:
            lines += [f"Relocalisation: {r.message}", ""]
        if strips:
            lines += ["```", _scale(lo, hi)]
            lines += [f"{name:<12}{s}" for name, s in strips] + ["```", "`█` covered / relocalised, `·` gap, "
                                                                  "`x` lost frame, blank: nothing there", ""]
    lines += ["## Forecast against reality", ""]
    if not report.forecast.get("available"):
        lines += [report.forecast["message"], ""]
    else:
        lines += [f"Forecast: {report.forecast['fix_rule']}. Drive: {cfg.bad_rule()}.", ""]
        for c in report.drives:
            lines += [f"### Drive `{c.drive}`", ""]
            if c.status != "compared":
                lines += [c.message, ""]
                continue
            lines += [f"{c.samples_compared} route samples, **{agreement_text(c)}** "
                      f"(epochs {', '.join(c.epochs_utc)}; bad fixes {c.bad_fixes['any']} of {c.fixes_compared}).", ""]
            lines += _table(["samples", "drive bad", "drive good"], confusion_rows(c.confusion))
            lines += _table(STRETCH_HEADER, [stretch_row(x) for x in c.stretches if x["samples"]])
            s = c.strip
            L = report.route_length_m
            lines += ["```", _scale(0, L),
                      f"{'forecast':<12}{text_strip(0, L, s['chainage_m'], _forecast_states(s), {0: '=', 2: '?', 1: '#'})}",
                      f"{'drive':<12}{text_strip(0, L, s['chainage_m'], s['drive_bad'], {False: '=', True: '#'})}",
                      "```", "`#` denied / bad, `=` GNSS / good, `?` forecast unknown (partial DSM), blank: not driven", ""]
            if c.missed:
                lines += ["GNSS bad where the forecast expected a fix, outside every visual segment: " +
                          ", ".join(f"{m['start_m']:.0f}–{m['end_m']:.0f} m" for m in c.missed), ""]
    return "\n".join(lines).rstrip() + "\n"


def _forecast_states(strip: dict):
    """Per sample 0 GNSS, 1 denied, 2 unknown."""
    import numpy as np

    fd = np.asarray(strip["forecast_denied"], bool)
    fu = np.asarray(strip.get("forecast_unknown", np.zeros_like(fd)), bool)
    return np.where(fd, 1, np.where(fu, 2, 0))
