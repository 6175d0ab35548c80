"""Ready or needs work: the rules, each failed one a reason the report prints.

Reasons decide the verdict; notes are said but do not (e.g. no reference to measure an error
against: the relocalisation success still counts, the missing error figure is stated).
"""

from __future__ import annotations

from geoloc_studio.qa.config import QaConfig

READY = "ready"
NEEDS_WORK = "needs work"


def segment_verdict(seg, config: QaConfig, project_path: str = "PROJECT") -> tuple[str, list[str], list[str]]:
    """(verdict, reasons, notes) of a :class:`~geoloc_studio.qa.report.SegmentQa`; the commands it
    suggests name ``project_path``."""
    reasons: list[str] = []
    notes: list[str] = []
    p = seg.pack
    if not p.valid:
        reasons.append(f"map pack: {p.error}" + ("" if p.present else
                       f"; build it: geoloc-studio build-map {project_path} --segment {seg.id} --drive NAME"))
        return NEEDS_WORK, reasons, notes
    if not p.matches_segment:
        b = p.built_for or {}
        reasons.append(f"map pack was built for {b.get('start_m')}-{b.get('end_m')} m; the segment is now "
                       f"{seg.start_m:g}-{seg.end_m:g} m: rebuild it")
    c = seg.coverage
    if c is not None:
        if c.share < config.min_coverage:
            reasons.append(f"coverage {c.share:.1%} < {config.min_coverage:.0%} (keyframes within "
                           f"{config.coverage_radius_m:g} m of the route)")
        long_gaps = [g for g in c.gaps if g.length_m > config.max_gap_m]
        if long_gaps:
            reasons.append("gaps longer than " + f"{config.max_gap_m:g} m: " +
                           ", ".join(f"{g.start_m:.1f}-{g.end_m:.1f} m ({g.length_m:.1f} m)" for g in long_gaps))
    r = seg.reloc
    if r.status != "ok":
        reasons.append(f"relocalisation: {r.message}")
    else:
        if r.success_rate < config.min_success_rate:
            reasons.append(f"relocalisation of drive '{r.drive}': {r.relocalised}/{r.tried} frames "
                           f"({r.success_rate:.1%}) < {config.min_success_rate:.0%}")
        if r.tried_coverage is not None and r.tried_coverage < config.min_tried_coverage:
            reasons.append(f"relocalisation of drive '{r.drive}' tried frames over only {r.tried_coverage:.0%} of the "
                           f"segment (< {config.min_tried_coverage:.0%})")
        if r.errors:
            med = r.errors.get("median_m", r.errors.get("median_h_m"))
            p95 = r.errors.get("p95_m", r.errors.get("p95_h_m"))
            if med is not None and med > config.max_median_error_m:
                reasons.append(f"median position error {med:.3f} m > {config.max_median_error_m:g} m")
            if p95 is not None and p95 > config.max_p95_error_m:
                reasons.append(f"95th percentile position error {p95:.3f} m > {config.max_p95_error_m:g} m")
        else:
            notes.append(r.reference.get("note", "no usable reference: position error not measured"))
    if r.stale_runs:
        notes.append(f"stale relocalisation run(s) not used: {', '.join(r.stale_runs)} (pack rebuilt since)")
    if p.vs_servcity is not None and p.vs_servcity > 1.0:
        notes.append(f"pack size {p.bytes_per_100m / 1e6:.2f} MB per 100 m is above the first paper's "
                     f"{config.servcity_mb_per_100m:g} MB")
    return (READY if not reasons else NEEDS_WORK), reasons, notes


def project_verdict(verdicts: list[str]) -> str:
    """Ready when every visual segment is ready (a project without visual segments has nothing to check)."""
    return READY if all(v == READY for v in verdicts) else NEEDS_WORK
