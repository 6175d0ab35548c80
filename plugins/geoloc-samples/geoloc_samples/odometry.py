"""Wheel odometry for the sample and test drives: nav_msgs/Odometry at 50 Hz from a ground-truth
trajectory, with the errors a real vehicle's wheel odometry has.

- a **scale error** from the tyre radius (pressure, wear, load: the rolling radius differs from
  the nominal one by 0.5-2 %), constant over a drive: every speed is (1 + scale_error) x the truth;
- white **speed noise** (encoder quantisation, 0.03 m/s at 50 Hz), reported in the twist covariance;
- a small **yaw-rate bias** (0.05-0.15 deg/s, a gyro's or a differential-wheel-speed's) plus
  noise, so the integrated pose drifts in heading as a real one does.

The pose is integrated from those speeds in the ``odom`` frame (origin and heading zero at the
first message); the twist is in ``base_link`` (x forward). Deterministic for a seed.
"""

from __future__ import annotations

import math

import numpy as np

RATE_HZ = 50.0
SPEED_NOISE_M_S = 0.03
YAW_RATE_NOISE_RAD_S = 0.004


def wheel_odometry(t_s: np.ndarray, xy_m: np.ndarray, seed: int, rate_hz: float = RATE_HZ,
                   scale_error: float | None = None, yaw_rate_bias_rad_s: float | None = None) -> dict[str, np.ndarray]:
    """Odometry messages for a vehicle whose true positions are ``xy_m`` (n, 2) at ``t_s`` (n,).

    ``scale_error`` (None: drawn, 0.5-2 % of either sign) and ``yaw_rate_bias_rad_s`` (None:
    drawn, 0.05-0.15 deg/s) are the drive's constant errors. Returns arrays at ``rate_hz`` over
    the trajectory's span: ``t_s``, ``position_m`` (m, 3) and ``yaw_rad`` in the odom frame,
    ``speed_m_s`` and ``yaw_rate_rad_s`` (measured), ``speed_var_m2_s2``, plus the drawn
    ``scale_error`` and ``yaw_rate_bias_rad_s`` (0-d arrays) and the true ``travel_m``.
    """
    rng = np.random.default_rng(seed)
    if scale_error is None:
        scale_error = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.005, 0.02))
    if yaw_rate_bias_rad_s is None:
        yaw_rate_bias_rad_s = float(rng.choice([-1.0, 1.0]) * math.radians(rng.uniform(0.05, 0.15)))
    t_s, xy_m = np.asarray(t_s, float), np.asarray(xy_m, float)
    dt = 1.0 / rate_hz
    t = np.arange(t_s[0], t_s[-1] + 1e-9, dt)
    # the true path length and heading at every odometry stamp (linear between the truth's samples)
    s_true = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy_m, axis=0), axis=1))])
    travel = np.interp(t, t_s, s_true)
    d = np.gradient(xy_m, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))  # ENU: counter-clockwise from east
    yaw_true = np.interp(t, t_s, heading)
    v_true = np.gradient(travel, t) if len(t) > 1 else np.zeros(len(t))
    w_true = np.gradient(yaw_true, t) if len(t) > 1 else np.zeros(len(t))
    v = np.maximum(v_true * (1.0 + scale_error) + rng.normal(0.0, SPEED_NOISE_M_S, len(t)) * (v_true > 0.05), 0.0)
    w = w_true + yaw_rate_bias_rad_s + rng.normal(0.0, YAW_RATE_NOISE_RAD_S, len(t))
    yaw = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dt)])
    step = np.concatenate([[0.0], 0.5 * (v[1:] + v[:-1]) * dt])
    mid = yaw - 0.5 * np.concatenate([[0.0], np.diff(yaw)])
    pos = np.zeros((len(t), 3))
    pos[:, 0] = np.cumsum(step * np.cos(mid))
    pos[:, 1] = np.cumsum(step * np.sin(mid))
    return {"t_s": t, "position_m": pos, "yaw_rad": yaw, "speed_m_s": v, "yaw_rate_rad_s": w,
            "speed_var_m2_s2": np.full(len(t), SPEED_NOISE_M_S ** 2), "travel_m": travel,
            "scale_error": np.array(scale_error), "yaw_rate_bias_rad_s": np.array(yaw_rate_bias_rad_s)}


def write_odometry(writer, odo: dict[str, np.ndarray], index: int, t0_ns: int = 0, log_delay_ns: int = 0) -> None:
    """Message ``index`` of ``odo`` (from :func:`wheel_odometry`; its times + ``t0_ns``) to a ROS 2
    ``DriveWriter``."""
    t_ns = t0_ns + int(round(float(odo["t_s"][index]) * 1e9))
    yaw = float(odo["yaw_rad"][index])
    # the pose's uncertainty grows with the distance driven (the scale error's share of it)
    s = float(odo["travel_m"][index])
    pose_var = ((0.02 * s) ** 2, (0.02 * s) ** 2, 1e-4, 1e-4, 1e-4, (math.radians(0.1) * odo["t_s"][index]
                                                                    - math.radians(0.1) * odo["t_s"][0]) ** 2 + 1e-6)
    var_v = float(odo["speed_var_m2_s2"][index])
    writer.odometry(t_ns, odo["position_m"][index], [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)],
                    [float(odo["speed_m_s"][index]), 0.0, 0.0], [0.0, 0.0, float(odo["yaw_rate_rad_s"][index])],
                    pose_var=pose_var, twist_var=(var_v, 1e-4, 1e-4, 1e-4, 1e-4, YAW_RATE_NOISE_RAD_S ** 2),
                    log_ns=t_ns + log_delay_ns)


def add_odometry_to_mcap(src, dst, truth: np.ndarray, seed: int, **kwargs) -> dict:
    """Copy the ROS 2 MCAP drive ``src`` to ``dst`` message for message, adding wheel odometry
    (``/odom``, from ``truth`` rows (t_s, x_m, y_m, ...) by :func:`wheel_odometry`) in time order.

    For a drive recorded before odometry was written: its frames and fixes stay byte-identical, so
    a benchmark can add the lever without rendering again. Returns :func:`wheel_odometry`'s arrays.
    """
    from mcap.reader import make_reader

    from geoloc_studio.drives.write import DriveWriter

    truth = np.asarray(truth, float)
    odo = wheel_odometry(truth[:, 0], truth[:, 1:3], seed, **kwargs)
    odo_ns = np.round(odo["t_s"] * 1e9).astype(np.int64)
    j = 0
    with open(src, "rb") as fi, DriveWriter(dst) as w:
        for schema, channel, msg in make_reader(fi).iter_messages(log_time_order=True):
            while j < len(odo_ns) and odo_ns[j] <= msg.log_time:
                write_odometry(w, odo, j)
                j += 1
            w.copy_message(schema, channel, msg)
        for k in range(j, len(odo_ns)):
            write_odometry(w, odo, k)
    return odo
