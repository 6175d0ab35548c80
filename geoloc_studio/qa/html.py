"""The QA report as one self-contained HTML page: inline CSS and SVG, nothing fetched at view time."""

from __future__ import annotations

from html import escape

from geoloc_studio.qa import svg
from geoloc_studio.qa.text import (
    STRETCH_HEADER,
    SUMMARY_HEADER,
    agreement_text,
    confusion_rows,
    num,
    stretch_row,
    summary_row,
)

CSS = """
body{font:14px/1.45 system-ui,sans-serif;color:#222;margin:24px auto;max-width:960px;padding:0 16px}
h1{font-size:22px;margin:0 0 4px} h2{font-size:18px;margin:28px 0 8px;border-bottom:1px solid #ddd}
h3{font-size:15px;margin:18px 0 6px}
table{border-collapse:collapse;margin:6px 0 10px;font-size:13px} td,th{border:1px solid #d5d8dc;padding:3px 7px;text-align:left}
th{background:#f3f4f6} td.n{text-align:right;font-variant-numeric:tabular-nums}
.badge{display:inline-block;padding:1px 9px;border-radius:10px;color:#fff;font-weight:600}
.ready{background:#2e9d4c} .needs{background:#d23c3c} .muted{color:#666} ul{margin:4px 0 8px}
.reason{color:#a12424} svg{display:block;margin:4px 0} details{margin:4px 0}
"""


def _badge(verdict: str) -> str:
    return f'<span class="badge {"ready" if verdict == "ready" else "needs"}">{escape(verdict)}</span>'


def _table(header: list[str], rows: list[list[str]], numeric: set[int] = frozenset()) -> str:
    head = "".join(f"<th>{escape(h)}</th>" for h in header) if any(header) else ""
    body = "".join("<tr>" + "".join(f'<td{" class=n" if i in numeric else ""}>{escape(str(c))}</td>'
                                    for i, c in enumerate(r)) + "</tr>" for r in rows)
    return f"<table>{f'<tr>{head}</tr>' if head else ''}{body}</table>"


def _segment(seg, cfg) -> str:
    p, c, d, r = seg.pack, seg.coverage, seg.density, seg.reloc
    window = (seg.start_m - seg.margin_m, seg.end_m + seg.margin_m)
    out = [f'<h2 id="{escape(seg.id)}">{escape(seg.id)} · {seg.start_m:g}–{seg.end_m:g} m · {_badge(seg.verdict)}</h2>']
    if seg.reasons:
        out.append("<ul>" + "".join(f'<li class="reason">{escape(x)}</li>' for x in seg.reasons) + "</ul>")
    if seg.notes:
        out.append("<ul>" + "".join(f'<li class="muted">{escape(x)}</li>' for x in seg.notes) + "</ul>")
    out.append("<h3>Map pack</h3>")
    if p.valid:
        b = p.built_for or {}
        rows = [["path", p.path], ["checksums", "all files verified"],
                ["built for", f"{b.get('start_m')}–{b.get('end_m')} m (margin {b.get('margin_m')} m) from drive "
                              f"'{p.source_drive}', {p.created_utc}"],
                ["points / keyframes / tiles", f"{p.points} / {p.keyframes} / {p.tiles}"],
                ["size", f"{p.bytes_total / 1e6:.2f} MB over {num(p.mapped_length_m)} m mapped = "
                         f"{num(p.bytes_per_100m / 1e6 if p.bytes_per_100m else None, '.3f')} MB per 100 m"],
                ["against the papers", f"{num(p.vs_servcity, '.3f')} x the first paper's {cfg.servcity_mb_per_100m:g} MB "
                                       f"per 100 m; {num(p.vs_vpcm, '.2f')} x the VPCM paper's {cfg.vpcm_mb_per_100m:g} MB"],
                ["georeferencing residual", f"{num(p.georef_rmse_m, '.3f')} m RMSE to the GNSS fixes used"]]
        out.append(_table(["", ""], rows))
    else:
        out.append(f'<p class="reason">{escape(p.error or "")}</p>')
    if c is not None:
        out.append(f"<h3>Coverage: {c.share:.1%} of the segment within {c.radius_m:g} m of a keyframe</h3>")
        out.append(svg.coverage_strip(seg.start_m, seg.end_m, window, c.keyframe_chainage_m, c.gaps, c.radius_m,
                                      f"coverage of {seg.id}"))
        out.append(f"<p>{c.keyframes_in_segment} keyframes inside the segment; keyframes span "
                   f"{num(c.mapped_start_m)}–{num(c.mapped_end_m)} m. " +
                   ("Gaps: " + ", ".join(f"{g.start_m:.1f}–{g.end_m:.1f} m ({g.length_m:.1f} m)" for g in c.gaps)
                    if c.gaps else "No gaps.") + "</p>")
    if d is not None:
        s = d.stats()
        out.append(f"<h3>Point density per {d.bin_m:g} m</h3>")
        out.append(svg.density_bars(d.edges_m, d.points, seg.start_m, seg.end_m, f"point density of {seg.id}"))
        if s["min"] is not None:
            out.append(f"<p>{d.total_points} points; inside the segment {s['min']}–{s['max']} per {d.bin_m:g} m "
                       f"(median {s['median']:.0f}); sparsest {s['sparsest_bin_m'][0]:g}–{s['sparsest_bin_m'][1]:g} m.</p>")
    out.append("<h3>Relocalisation</h3>")
    if r.status != "ok":
        out.append(f'<p class="reason">{escape(r.message)}</p>')
        return "".join(out)
    rows = [["drive", f"{r.drive} (run {r.run_file}, {r.created_utc})"],
            ["frames", f"{r.relocalised} of {r.tried} relocalised ({r.success_rate:.1%}); "
                       f"mean {num(r.mean_ms, '.0f')} ms per frame"],
            ["tried frames cover", f"{r.tried_coverage:.0%} of the segment"],
            ["reference", r.reference.get("note", "")]]
    if r.errors:
        e = r.errors
        if "median_m" in e:
            rows.append(["position error (3D)", f"median {e['median_m']:.3f} m, 95th percentile {e['p95_m']:.3f} m, "
                                                f"max {e['max_m']:.3f} m over {r.reference['frames']} frames"])
        if "median_h_m" in e:
            rows.append(["horizontal error", f"median {e['median_h_m']:.3f} m, 95th percentile {e['p95_h_m']:.3f} m, "
                                             f"max {e['max_h_m']:.3f} m"])
    else:
        rows.append(["position error", "not measured (no usable reference)"])
    rows.append(["longest lost stretch", f"{r.longest_failed_m:.1f} m"])
    out.append(_table(["", ""], rows))
    f = r.frames
    out.append(svg.relocalisation_plot(f["chainage_m"], f["success"], f["error_m"], seg.start_m, seg.end_m, window,
                                       f"relocalisation of {r.drive} against {seg.id}"))
    if r.failed:
        out.append(f"<details><summary>{len(r.failed)} lost frames</summary>" + _table(
            ["stamp (s)", "chainage (m)", "matches", "inliers"],
            [[f"{x['stamp_s']:.3f}", num(x["chainage_m"]), str(x["matches"]), str(x["inliers"])] for x in r.failed],
            {0, 1, 2, 3}) + "</details>")
    return "".join(out)


def _drive(c, report, stretches) -> str:
    out = [f"<h3>Drive '{escape(c.drive)}'</h3>"]
    if c.status != "compared":
        out.append(f'<p class="muted">{escape(c.message)}</p>')
        return "".join(out)
    bf = c.bad_fixes
    out.append(f"<p>{c.fixes_compared} of {c.fixes} fixes on the route compared, at forecast epoch(s) "
               f"{escape(', '.join(c.epochs_utc))} (at most {c.max_epoch_offset_s:.0f} s from the fixes). Bad fixes: "
               f"{bf['any']} ({bf['no_fix']} without a position, {bf['sigma']} with sigma above the limit, "
               f"{bf['jump']} jumps). <b>{c.samples_compared} route samples, {escape(agreement_text(c))}.</b></p>")
    out.append(_table(["samples", "drive bad", "drive good"], confusion_rows(c.confusion), {1, 2}))
    s = c.strip
    spacing = report.forecast.get("sample_spacing_m") or 5.0
    out.append(svg.forecast_strip(report.route_length_m, s["chainage_m"], s["forecast_denied"], s["drive_bad"],
                                  stretches, float(spacing), f"forecast against drive {c.drive}",
                                  s.get("forecast_unknown")))
    out.append(_table(STRETCH_HEADER, [stretch_row(x) for x in c.stretches if x["samples"]], {3, 4, 5, 6, 7}))
    if c.missed:
        out.append('<p class="reason">GNSS bad where the forecast expected a fix, outside every visual segment: ' +
                   ", ".join(f"{m['start_m']:.0f}–{m['end_m']:.0f} m" for m in c.missed) + "</p>")
    return "".join(out)


def render_html(report) -> str:
    cfg = report.config
    out = [f"<!doctype html><html lang=en><head><meta charset=utf-8><title>QA report · {escape(report.project)}</title>"
           f"<style>{CSS}</style></head><body>",
           f"<h1>QA report · {escape(report.project)} {_badge(report.verdict)}</h1>",
           f'<p class="muted">{escape(report.created_utc)} · route {report.route_length_m:.0f} m · '
           f"{len(report.segments)} visual segment(s) from the {escape(report.segments_source)}</p>"]
    for w in report.reasons + report.warnings:
        out.append(f'<p class="reason">{escape(w)}</p>')
    if report.segments:
        out.append(_table(SUMMARY_HEADER, [summary_row(s) for s in report.segments], {3, 4, 5, 6, 7}))
    else:
        out.append("<p>No visual segments: nothing needs a visual map.</p>")
    out.append(svg.legend([(svg.GOOD, "covered / relocalised / good"), (svg.BAD, "gap / lost / bad or denied"),
                           (svg.VISUAL, "visual segment"), (svg.UNKNOWN, "forecast unknown"),
                           (svg.NONE, "not driven")]))
    for seg in report.segments:
        out.append(_segment(seg, cfg))
    out.append("<h2>Forecast against reality</h2>")
    if not report.forecast.get("available"):
        out.append(f'<p class="reason">{escape(report.forecast["message"])}</p>')
    else:
        fc = report.forecast
        out.append(f"<p>Forecast: {escape(fc['fix_rule'])}; epochs every {fc['step_s']} s over "
                   f"{escape(fc['window_utc'][0])} .. {escape(fc['window_utc'][1])}, each drive compared at the epoch "
                   f"nearest its own time.<br>Drive: {escape(cfg.bad_rule())}.</p>")
        if not report.drives:
            out.append("<p>The project has no drives.</p>")
        for c in report.drives:
            out.append(_drive(c, report, report.stretches))
    out.append("<h2>Thresholds</h2>")
    out.append(_table(["setting", "value"], [[k, str(v)] for k, v in cfg.to_dict().items()]))
    out.append("</body></html>\n")
    return "".join(out)
