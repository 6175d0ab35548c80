"""The thresholds behind every QA verdict, in one place so the report can print them."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class QaConfig:
    # coverage: a stretch of the segment is covered when a keyframe stands within this distance
    coverage_radius_m: float = 5.0
    min_coverage: float = 0.95
    max_gap_m: float = 10.0
    density_bin_m: float = 10.0
    # relocalisation of the QA drive
    min_success_rate: float = 0.90
    max_median_error_m: float = 0.30
    max_p95_error_m: float = 1.00
    min_reference_frames: int = 5  # fewer frames with a reference: no error figure at all
    min_tried_coverage: float = 0.90  # share of the segment within coverage_radius_m of a tried frame
    # a drive fix good enough to measure a relocalised pose against: RTK with a tight covariance
    reference_min_status: int = 2
    reference_max_sigma_h_m: float = 0.10
    reference_max_dt_s: float = 0.15
    # forecast vs drives: a fix is "bad" when it has no position, reports a horizontal sigma
    # above bad_sigma_h_m, or its step from the fix before differs by more than jump_m from the
    # step the local median velocity predicts (steps of at most max_jump_dt_s)
    bad_sigma_h_m: float = 1.0
    jump_m: float = 2.0
    max_jump_dt_s: float = 1.0
    max_off_route_m: float = 15.0  # fixes farther than this from the route are not compared
    min_bad_share: float = 0.5  # a route sample is "drive bad" when at least this share of its fixes are bad
    # storage figures from the papers (MB per 100 m of mapped road)
    servcity_mb_per_100m: float = 30.0  # paper 1: ~30 MB of visual features per 100 m
    vpcm_mb_per_100m: float = 0.15  # paper 2: KITTI 00, 5.7 MB over ~3.7 km

    def to_dict(self) -> dict:
        return asdict(self)

    def bad_rule(self) -> str:
        """The rule for a bad drive fix, as the report states it."""
        return (f"a fix is bad when it has no position (status no fix), or its reported horizontal sigma "
                f"(from the NavSatFix covariance) exceeds {self.bad_sigma_h_m:g} m, or its step from the fix before it "
                f"differs by more than {self.jump_m:g} m from the step the drive's local median velocity predicts "
                f"(steps of at most {self.max_jump_dt_s:g} s); a route sample is bad when at least "
                f"{self.min_bad_share:.0%} of the drive's fixes nearest to it are bad")
