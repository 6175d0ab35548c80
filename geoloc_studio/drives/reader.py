"""Streaming MCAP drive reader: ROS 2 CDR and Foxglove (protobuf, JSON) camera, GNSS and IMU messages.

The file is read linearly, one record (one chunk) at a time, so memory stays bounded by the
chunk size whatever the file size. Damage is reported, never fatal: a chunk that fails its CRC
or does not decompress is skipped with a warning naming its offset; a truncated file or a
broken record frame ends the read there, with a warning naming the offset; a file without a
summary/index is simply scanned (a note says so).

Topics are picked per role (``image``, ``camera_info``, ``gnss``, ``imu``, ``odometry``) by schema name; an
explicit ``topics`` mapping (the project's ``inputs.drives[].topics``) overrides the choice.
Times are header stamps in integer nanoseconds since the Unix epoch; where a message has no
stamp (zero), its log time is used and counted.
"""

from __future__ import annotations

import base64
import json
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geoloc_studio.errors import InputError

ROLE_SCHEMAS: dict[str, tuple[str, ...]] = {
    "image": ("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image", "foxglove.CompressedImage",
              "foxglove.RawImage"),
    "camera_info": ("sensor_msgs/msg/CameraInfo", "foxglove.CameraCalibration"),
    "gnss": ("sensor_msgs/msg/NavSatFix", "foxglove.LocationFix"),
    "imu": ("sensor_msgs/msg/Imu",),
    # wheel odometry: nav_msgs/Odometry (pose + twist) or the bare velocity, geometry_msgs/TwistStamped
    "odometry": ("nav_msgs/msg/Odometry", "geometry_msgs/msg/TwistStamped"),
}
# beyond these a vehicle's odometry is not a measurement (a unit error, a corrupt message)
MAX_SPEED_M_S = 100.0
MAX_YAW_RATE_RAD_S = 10.0
_MAGIC = b"\x89MCAP0\r\n"


def _norm_schema(name: str) -> str:
    """``sensor_msgs/CompressedImage`` (ROS 1 style) -> ``sensor_msgs/msg/CompressedImage``."""
    parts = name.split("/")
    if len(parts) == 2 and not name.startswith("foxglove"):
        return f"{parts[0]}/msg/{parts[1]}"
    return name


def role_of(schema_name: str) -> str | None:
    s = _norm_schema(schema_name)
    for role, names in ROLE_SCHEMAS.items():
        if s in names:
            return role
    return None


# ----------------------------------------------------------------------------- messages


@dataclass
class ImageMsg:
    topic: str
    stamp_ns: int
    log_ns: int
    format: str  # "jpeg", "png" or a raw encoding such as "rgb8"
    data: bytes
    width: int = 0  # raw images only; compressed: 0 until decoded
    height: int = 0
    step: int = 0

    @property
    def compressed(self) -> bool:
        return self.width == 0

    def decode(self) -> np.ndarray | None:
        """RGB uint8 (h, w, 3), or None if the bytes do not decode."""
        import cv2

        if self.compressed:
            arr = cv2.imdecode(np.frombuffer(self.data, np.uint8), cv2.IMREAD_COLOR)
            return None if arr is None else cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)
        enc = self.format.lower()
        ch = {"rgb8": 3, "bgr8": 3, "mono8": 1, "rgba8": 4, "bgra8": 4}.get(enc)
        if ch is None or len(self.data) < self.height * self.step or self.step < self.width * ch:
            return None
        a = np.frombuffer(self.data, np.uint8)[: self.height * self.step].reshape(self.height, self.step)
        a = a[:, : self.width * ch].reshape(self.height, self.width, ch)
        if enc == "mono8":
            return np.repeat(a, 3, axis=2)
        if enc.startswith("bgr"):
            a = a[..., 2::-1] if ch == 3 else a[..., [2, 1, 0]]
        return np.ascontiguousarray(a[..., :3])


@dataclass
class CameraInfoMsg:
    topic: str
    stamp_ns: int
    width: int
    height: int
    K: np.ndarray  # (3, 3)
    D: np.ndarray
    distortion_model: str


@dataclass
class GnssMsg:
    """A decoded NavSatFix / LocationFix message: WGS84, as recorded (see mapping.frames.GnssFix for
    the fix in the working CRS)."""

    topic: str
    stamp_ns: int
    log_ns: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    status: int  # NavSatStatus: -1 no fix, 0 fix, 1 SBAS, 2 GBAS/RTK; Foxglove: 0 or -1 (unknown covariance)
    covariance_m2: np.ndarray  # (9,) ENU, row-major
    covariance_type: int

    @property
    def valid(self) -> bool:
        return self.status >= 0 and np.isfinite(self.lat_deg) and np.isfinite(self.lon_deg)

    @property
    def sigma_h_m(self) -> float:
        c = self.covariance_m2
        return float(np.sqrt(max(c[0], 0) + max(c[4], 0)) / np.sqrt(2)) if self.covariance_type else float("nan")


@dataclass
class ImuMsg:
    topic: str
    stamp_ns: int
    orientation_xyzw: np.ndarray
    gyro_rad_s: np.ndarray
    accel_m_s2: np.ndarray


@dataclass
class OdometryMsg:
    """A nav_msgs/Odometry or geometry_msgs/TwistStamped: the vehicle's velocity in its own frame
    (``linear_m_s`` x forward) and, for Odometry, its integrated pose in the odometry frame."""

    topic: str
    stamp_ns: int
    linear_m_s: np.ndarray  # (3,) in the child (vehicle) frame
    angular_rad_s: np.ndarray  # (3,)
    position_m: np.ndarray | None  # (3,) Odometry only
    orientation_xyzw: np.ndarray | None
    speed_var_m2_s2: float  # twist covariance of linear x (0: not reported)

    @property
    def speed_m_s(self) -> float:
        return float(np.hypot(self.linear_m_s[0], self.linear_m_s[1]))


# ----------------------------------------------------------------------------- the reader


@dataclass
class ChannelStats:
    id: int
    topic: str
    schema: str
    schema_encoding: str
    message_encoding: str
    role: str | None = None
    count: int = 0
    first_stamp_ns: int | None = None
    last_stamp_ns: int | None = None
    undecodable: int = 0
    log_time_stamps: int = 0
    non_monotonic: int = 0
    implausible: int = 0
    implausible_reason: str = ""  # the first one, for the message
    _prev: int | None = None

    @property
    def rate_hz(self) -> float:
        if self.count < 2 or self.first_stamp_ns is None or self.last_stamp_ns == self.first_stamp_ns:
            return 0.0
        return (self.count - 1) / ((self.last_stamp_ns - self.first_stamp_ns) / 1e9)


@dataclass
class ReadReport:
    """What a pass over the file found besides the messages: channels, damage, notes."""

    channels: dict[int, ChannelStats] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    has_summary: bool | None = None
    complete: bool = False  # reached the footer
    bytes_read: int = 0


class DriveReader:
    """Read one MCAP drive. ``topics`` maps roles to topic names (overrides the auto choice)."""

    def __init__(self, path: str | Path, topics: dict[str, str] | None = None):
        self.path = Path(path)
        self.topics_override = dict(topics or {})
        if not self.path.is_file():
            raise InputError(f"{self.path}: drive file not found", self.path)
        with open(self.path, "rb") as f:
            head = f.read(8)
        if head != _MAGIC:
            # what the file holds is not echoed: it may be anyone's (item 8 of the hostile-input issue)
            raise InputError(f"{self.path}: not an MCAP file (it does not start with the 8-byte MCAP magic "
                             f"\\x89MCAP0\\r\\n{'; it is shorter than 8 bytes' if len(head) < 8 else ''})", self.path)
        self.report = ReadReport()
        self._decoders: dict[int, object] = {}
        self._picked: dict[str, str] = {}

    # -- raw records ---------------------------------------------------------------------
    def _records(self) -> Iterator[tuple[object, object, object]]:
        """Yield (schema, channel, message) records in file order; damage goes to the report."""
        from mcap.exceptions import McapError
        from mcap.records import Channel, Chunk, Footer, Message, Schema
        from mcap.stream_reader import StreamReader, breakup_chunk

        rep = self.report = ReadReport()
        size = self.path.stat().st_size
        schemas, channels = self._summary_records()
        orphans = 0
        with open(self.path, "rb") as f:
            records = StreamReader(f, emit_chunks=True, record_size_limit=size).records
            while True:
                offset = f.tell()
                try:
                    rec = next(records)
                except StopIteration:
                    break
                except (McapError, struct.error, ValueError, EOFError, OSError, MemoryError, OverflowError) as exc:
                    # a record longer than the rest of the file: the file was cut short
                    cut = f.tell() >= size or any(k in type(exc).__name__ for k in ("EndOfFile", "RecordLengthLimit"))
                    what = "truncated" if cut else "damaged"
                    rep.warnings.append(f"{self.path}: file {what} at byte offset {offset} of {size} "
                                        f"({type(exc).__name__}: {exc}); read the messages before it")
                    break
                rep.bytes_read = f.tell()
                inner = [rec]
                if isinstance(rec, Chunk):
                    try:
                        inner = breakup_chunk(rec, validate_crc=True)
                    except Exception as exc:  # noqa: BLE001 -- zstd/lz4/CRC errors have no common base class
                        rep.warnings.append(f"{self.path}: damaged chunk at byte offset {offset} "
                                            f"({type(exc).__name__}: {exc}); skipped its messages")
                        continue
                for r in inner:
                    if isinstance(r, Schema):
                        schemas[r.id] = r
                    elif isinstance(r, Channel):
                        channels[r.id] = r
                        if r.id not in rep.channels:
                            sch = schemas.get(r.schema_id)
                            rep.channels[r.id] = ChannelStats(
                                r.id, r.topic, _norm_schema(sch.name) if sch else "", sch.encoding if sch else "",
                                r.message_encoding, role_of(sch.name) if sch else None)
                    elif isinstance(r, Message):
                        ch = channels.get(r.channel_id)
                        if ch is None:
                            orphans += 1
                            continue
                        if ch.id not in rep.channels:
                            sch = schemas.get(ch.schema_id)
                            rep.channels[ch.id] = ChannelStats(
                                ch.id, ch.topic, _norm_schema(sch.name) if sch else "", sch.encoding if sch else "",
                                ch.message_encoding, role_of(sch.name) if sch else None)
                        yield schemas.get(ch.schema_id), ch, r
                if isinstance(rec, Footer):
                    rep.complete = True
                    rep.has_summary = rec.summary_start != 0
        if orphans:
            rep.warnings.append(f"{self.path}: {orphans} messages on channels whose definition was lost; skipped")
        if rep.has_summary is False:
            rep.warnings.append(f"{self.path}: no summary/index section; scanned linearly")

    def _summary_records(self) -> tuple[dict, dict]:
        """Schemas and channels from the summary section, when the file has a readable one.

        They let messages after a damaged chunk be decoded even when that chunk held their
        channel's definition.
        """
        from mcap.reader import make_reader

        try:
            with open(self.path, "rb") as f:
                summ = make_reader(f).get_summary()
        except Exception:  # noqa: BLE001 -- no footer, no summary or a damaged one: the linear pass must do
            return {}, {}
        if summ is None:
            return {}, {}
        return dict(summ.schemas), dict(summ.channels)

    # -- topic choice ---------------------------------------------------------------------
    def _choose(self, role: str, stats: ChannelStats) -> bool:
        """Whether ``stats``' topic serves ``role``: the override, else the first channel of its schema."""
        want = self.topics_override.get(role)
        if want is not None:
            return stats.topic == want
        if stats.role != role:
            return False
        return self._picked.setdefault(role, stats.topic) == stats.topic

    # -- decoding -------------------------------------------------------------------------
    def _decoder(self, schema, channel):
        dec = self._decoders.get(channel.id)
        if dec is None:
            enc = channel.message_encoding
            if enc == "cdr":
                from mcap_ros2.decoder import DecoderFactory

                dec = DecoderFactory().decoder_for(enc, schema)
            elif enc == "protobuf":
                from mcap_protobuf.decoder import DecoderFactory

                dec = DecoderFactory().decoder_for(enc, schema)
            elif enc == "json":
                dec = json.loads
            else:
                from geoloc_studio.plugins import DRIVE_DECODERS, load

                factory = load(DRIVE_DECODERS, enc)
                dec = factory(schema) if factory is not None else None
            if dec is None:
                raise ValueError(f"no decoder for message encoding {enc!r}")
            self._decoders[channel.id] = dec
        return dec

    def messages(self, roles: tuple[str, ...] = ("image", "camera_info", "gnss", "imu", "odometry")) -> Iterator[object]:
        """Decoded messages of the chosen topics, in file order (ImageMsg, CameraInfoMsg, GnssMsg, ImuMsg,
        OdometryMsg).

        Per-topic counts (messages, undecodable, log-time stamps, non-monotonic stamps) and the
        damage found accumulate in :attr:`report` as the iteration goes.
        """
        rep_channels = None
        for schema, ch, msg in self._records():
            rep_channels = self.report.channels
            st = rep_channels[ch.id]
            st.count += 1
            role = next((r for r in roles if self._choose(r, st)), None)
            if role is None or schema is None:
                continue
            try:
                obj = self._decoder(schema, ch)(msg.data)
                out = _convert(role, st.schema, ch.topic, obj, msg.log_time)
            except Implausible as exc:  # decoded, but the values cannot be true: counted apart, never used
                st.implausible += 1
                st.implausible_reason = st.implausible_reason or str(exc)
                continue
            except Exception:  # noqa: BLE001 -- a message the schema cannot parse is counted, not fatal
                st.undecodable += 1
                continue
            if out.stamp_ns == 0:
                out.stamp_ns = msg.log_time
                st.log_time_stamps += 1
            if st._prev is not None and out.stamp_ns < st._prev:
                st.non_monotonic += 1
            st._prev = out.stamp_ns
            st.first_stamp_ns = out.stamp_ns if st.first_stamp_ns is None else min(st.first_stamp_ns, out.stamp_ns)
            st.last_stamp_ns = out.stamp_ns if st.last_stamp_ns is None else max(st.last_stamp_ns, out.stamp_ns)
            yield out

    def topic_for(self, role: str) -> str | None:
        """The topic used for ``role`` (after a pass over the file), or None."""
        st = self.channel_for(role)
        return None if st is None else st.topic

    def channel_for(self, role: str) -> ChannelStats | None:
        """The channel (with its counts) used for ``role`` after a pass over the file, or None."""
        return next((st for st in self.report.channels.values() if self._choose(role, st)), None)


def _stamp_ros(h) -> int:
    return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)


def _stamp_fox(ts) -> int:
    if isinstance(ts, dict):
        return int(ts.get("sec", 0)) * 1_000_000_000 + int(ts.get("nsec", ts.get("nanosec", 0)))
    return int(ts.seconds) * 1_000_000_000 + int(ts.nanos)


def _get(obj, name, default=None):
    return obj.get(name, default) if isinstance(obj, dict) else getattr(obj, name, default)


def _bytes(v) -> bytes:
    if isinstance(v, str):
        return base64.b64decode(v)
    return bytes(v)


class Implausible(ValueError):
    """A message that decodes but holds values no sensor produces (latitude 95, a zero camera matrix)."""


def _check_intrinsics(K: np.ndarray, width: int, height: int) -> None:
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if not np.isfinite(K).all():
        raise Implausible("camera matrix K holds non-finite values")
    if not (fx > 0 and fy > 0):
        raise Implausible(f"camera matrix K has focal lengths fx = {fx:g}, fy = {fy:g} px (must be > 0)")
    if not (0.1 < fx / fy < 10):
        raise Implausible(f"camera matrix K has fx = {fx:g} and fy = {fy:g} px: not a camera's aspect")
    if abs(K[2, 0]) > 1e-9 or abs(K[2, 1]) > 1e-9 or abs(K[2, 2] - 1) > 1e-6 or abs(K[1, 0]) > 1e-9:
        raise Implausible(f"camera matrix K's last row is {K[2].tolist()}, not [0, 0, 1]")
    if width <= 0 or height <= 0:
        raise Implausible(f"camera info gives an image of {width} x {height} px")
    if not (0 < cx < width and 0 < cy < height):
        raise Implausible(f"camera matrix K's principal point ({cx:g}, {cy:g}) lies outside the {width} x {height} image")


def _check_fix(lat: float, lon: float, alt: float) -> None:
    if not (np.isfinite(lat) and np.isfinite(lon)):
        if np.isnan(lat) and np.isnan(lon):
            return  # NavSatFix's documented "no position": the fix is simply not valid
        raise Implausible(f"GNSS fix at latitude {lat!r}, longitude {lon!r}")
    if not (-90 <= lat <= 90 and -180 <= lon <= 360):
        raise Implausible(f"GNSS fix at latitude {lat:g}, longitude {lon:g} (latitude -90..90, longitude -180..360)")
    if np.isfinite(alt) and not (-1000 <= alt <= 20000):
        raise Implausible(f"GNSS fix at altitude {alt:g} m (a vehicle is between -1000 and 20000 m)")


def _vec(v) -> np.ndarray:
    return np.array([float(v.x), float(v.y), float(v.z)])


def _odometry(schema: str, topic: str, stamp: int, m) -> OdometryMsg:
    """An Odometry / TwistStamped message, refused (Implausible) when its numbers cannot be a vehicle's."""
    if schema.endswith("TwistStamped"):
        tw, pos, quat, var = m.twist, None, None, 0.0
    else:
        tw = m.twist.twist
        p, q = m.pose.pose.position, m.pose.pose.orientation
        pos, quat = _vec(p), np.array([float(q.x), float(q.y), float(q.z), float(q.w)])
        cov = list(m.twist.covariance)
        var = float(cov[0]) if len(cov) == 36 else 0.0
    lin, ang = _vec(tw.linear), _vec(tw.angular)
    values = np.concatenate([lin, ang] + ([pos, quat] if pos is not None else []) + [[var]])
    if not np.isfinite(values).all():
        raise Implausible("odometry holds non-finite values")
    if np.linalg.norm(lin) > MAX_SPEED_M_S:
        raise Implausible(f"odometry speed {np.linalg.norm(lin):g} m/s (a vehicle: below {MAX_SPEED_M_S:g})")
    if np.abs(ang).max() > MAX_YAW_RATE_RAD_S:
        raise Implausible(f"odometry turn rate {np.abs(ang).max():g} rad/s (a vehicle: below {MAX_YAW_RATE_RAD_S:g})")
    if var < 0:
        raise Implausible(f"odometry speed variance {var:g} (m/s)^2 is negative")
    return OdometryMsg(topic, stamp, lin, ang, pos, quat, var)


def _convert(role: str, schema: str, topic: str, m, log_ns: int):
    ros = schema.startswith(("sensor_msgs/", "nav_msgs/", "geometry_msgs/"))
    stamp = _stamp_ros(m.header) if ros else _stamp_fox(_get(m, "timestamp", {}) or {})
    if role == "image":
        if schema.endswith("CompressedImage"):
            return ImageMsg(topic, stamp, log_ns, str(_get(m, "format", "")), _bytes(_get(m, "data", b"")))
        return ImageMsg(topic, stamp, log_ns, str(_get(m, "encoding", "")), _bytes(_get(m, "data", b"")),
                        int(_get(m, "width", 0)), int(_get(m, "height", 0)), int(_get(m, "step", 0)))
    if role == "camera_info":
        K = np.asarray(list(_get(m, "k" if ros else "K", [])), float)
        if K.size != 9:
            raise ValueError("camera matrix must have 9 values")
        width, height = int(_get(m, "width", 0)), int(_get(m, "height", 0))
        _check_intrinsics(K.reshape(3, 3), width, height)
        return CameraInfoMsg(topic, stamp, width, height, K.reshape(3, 3),
                             np.asarray(list(_get(m, "d" if ros else "D", [])), float),
                             str(_get(m, "distortion_model", "")))
    if role == "gnss":
        cov = np.asarray(list(_get(m, "position_covariance", [])) or [0.0] * 9, float)
        ctype = int(_get(m, "position_covariance_type", 0) or 0)
        if ros:
            status = int(m.status.status)
        else:  # LocationFix has no status: an unknown covariance marks a position without a fix
            status = 0 if ctype > 0 else -1
        lat, lon, alt = float(_get(m, "latitude")), float(_get(m, "longitude")), float(_get(m, "altitude", 0.0))
        _check_fix(lat, lon, alt)
        return GnssMsg(topic, stamp, log_ns, lat, lon, alt, status, cov, ctype)
    if role == "odometry":
        return _odometry(schema, topic, stamp, m)
    q, g, a = m.orientation, m.angular_velocity, m.linear_acceleration
    return ImuMsg(topic, stamp, np.array([q.x, q.y, q.z, q.w]), np.array([g.x, g.y, g.z]), np.array([a.x, a.y, a.z]))


def open_drive(path: str | Path, topics: dict[str, str] | None = None) -> DriveReader:
    """A :class:`DriveReader` for ``path`` (checks that it exists and is an MCAP file)."""
    return DriveReader(path, topics)


__all__ = [
    "ROLE_SCHEMAS",
    "CameraInfoMsg",
    "DriveReader",
    "GnssMsg",
    "ImageMsg",
    "ImuMsg",
    "OdometryMsg",
    "open_drive",
    "role_of",
]
