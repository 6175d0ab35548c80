"""Wheel odometry of a drive as a track: the distance travelled since the first message, at every
message's stamp, and what it rests on.

The distance is the integral of the vehicle's speed (the twist's forward and lateral components;
trapezoids between messages), which nav_msgs/Odometry and geometry_msgs/TwistStamped both carry;
an Odometry topic that publishes a pose but zero twists gives it from the pose's path instead.
A gap between messages longer than ``max_gap_s`` breaks the track there (``piece`` counts the
pieces): a distance is never bridged across a gap, where the vehicle may have done anything.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from geoloc_studio.drives.reader import OdometryMsg

MAX_GAP_S = 0.25  # 50 Hz odometry that skips more than ~12 messages is broken there


@dataclass
class OdometryTrack:
    topic: str
    schema: str
    stamp_s: np.ndarray  # (n,) increasing
    travel_m: np.ndarray  # (n,) distance travelled since the first message
    travel_var_m2: np.ndarray  # (n,) its variance from the reported speed variances (0: none reported)
    piece: np.ndarray  # (n,) int: messages of one piece are joined by no gap over max_gap_s
    from_pose: bool  # the distance came from the pose's path (the twists were all zero)
    dropped: int = 0  # messages left out: stamps that repeat or go backwards

    @property
    def rate_hz(self) -> float:
        span = float(self.stamp_s[-1] - self.stamp_s[0]) if len(self.stamp_s) > 1 else 0.0
        return (len(self.stamp_s) - 1) / span if span > 0 else 0.0

    def at(self, stamps_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(travel_m, travel_var_m2, piece) at ``stamps_s``, linear between messages; NaN travel and
        piece -1 outside the track or inside a gap."""
        t = np.asarray(stamps_s, float)
        hi = np.searchsorted(self.stamp_s, t, side="left")
        exact = (hi < len(self.stamp_s)) & (self.stamp_s[np.minimum(hi, len(self.stamp_s) - 1)] == t)
        lo = np.clip(hi - 1, 0, len(self.stamp_s) - 1)
        hi = np.clip(hi, 0, len(self.stamp_s) - 1)
        lo = np.where(exact, hi, lo)
        inside = ((t >= self.stamp_s[0]) & (t <= self.stamp_s[-1])) & (self.piece[lo] == self.piece[hi])
        span = self.stamp_s[hi] - self.stamp_s[lo]
        w = np.where(span > 0, (t - self.stamp_s[lo]) / np.where(span > 0, span, 1.0), 0.0)
        travel = self.travel_m[lo] * (1 - w) + self.travel_m[hi] * w
        var = self.travel_var_m2[lo] * (1 - w) + self.travel_var_m2[hi] * w
        return (np.where(inside, travel, np.nan), np.where(inside, var, np.nan),
                np.where(inside, self.piece[lo], -1))

    def summary(self) -> dict:
        return {"topic": self.topic, "schema": self.schema, "messages": int(len(self.stamp_s)),
                "rate_hz": round(self.rate_hz, 2), "travel_m": round(float(self.travel_m[-1]), 2),
                "pieces": int(self.piece[-1]) + 1 if len(self.piece) else 0, "from_pose": self.from_pose,
                "dropped": self.dropped}


def odometry_track(messages: Sequence[OdometryMsg], schema: str, max_gap_s: float = MAX_GAP_S) -> OdometryTrack | None:
    """The track of one topic's decoded messages (None with fewer than two usable ones)."""
    msgs = sorted(messages, key=lambda m: m.stamp_ns)
    t_ns = np.array([m.stamp_ns for m in msgs], np.int64)
    keep = np.concatenate([[True], np.diff(t_ns) > 0]) if len(t_ns) else np.zeros(0, bool)
    msgs = [m for m, k in zip(msgs, keep) if k]
    if len(msgs) < 2:
        return None
    t = t_ns[keep] * 1e-9
    dt = np.diff(t)
    speed = np.array([m.speed_m_s for m in msgs])
    var = np.array([m.speed_var_m2_s2 for m in msgs])
    from_pose = not np.any(speed > 0) and all(m.position_m is not None for m in msgs)
    if from_pose:
        p = np.array([m.position_m for m in msgs])
        step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    else:
        step = 0.5 * (speed[1:] + speed[:-1]) * dt
    gap = dt > max_gap_s
    step = np.where(gap, 0.0, step)
    # each speed enters two trapezoids with half weight: a variance of var dt^2 per step
    step_var = np.where(gap, 0.0, 0.5 * (var[1:] + var[:-1]) * dt ** 2)
    return OdometryTrack(msgs[0].topic, schema, t, np.concatenate([[0.0], np.cumsum(step)]),
                         np.concatenate([[0.0], np.cumsum(step_var)]), np.concatenate([[0], np.cumsum(gap)]),
                         bool(from_pose), int((~keep).sum()))
