"""Writing drive recordings as MCAP: ROS 2 CDR messages or Foxglove protobuf / JSON schemas.

Used by the sample-drive generator and by the tests, so that the reader is exercised on the
same kind of file a vehicle logger writes. Times are integer nanoseconds since the Unix epoch.
"""

from __future__ import annotations

import base64
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_SEP = "=" * 80 + "\n"


def _msgdef(body: str, *deps: tuple[str, str]) -> str:
    text = body
    for name, dep in (*deps, ("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME)):
        text += _SEP + f"MSG: {name}\n" + dep
    return text


_QUAT = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
_VEC3 = "float64 x\nfloat64 y\nfloat64 z\n"
_NAVSATSTATUS = ("int8 STATUS_NO_FIX=-1\nint8 STATUS_FIX=0\nint8 STATUS_SBAS_FIX=1\nint8 STATUS_GBAS_FIX=2\n"
                 "uint16 SERVICE_GPS=1\nuint16 SERVICE_GLONASS=2\nuint16 SERVICE_COMPASS=4\n"
                 "uint16 SERVICE_GALILEO=8\nint8 status\nuint16 service\n")
_TWIST = "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n"
_ROI = "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n"

#: ROS 2 message definitions (with their dependencies appended, as ros2 bag writes them).
ROS2_MSGDEFS: dict[str, str] = {
    "sensor_msgs/msg/CompressedImage": _msgdef("std_msgs/Header header\nstring format\nuint8[] data\n"),
    "sensor_msgs/msg/Image": _msgdef("std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
                                     "uint8 is_bigendian\nuint32 step\nuint8[] data\n"),
    "sensor_msgs/msg/CameraInfo": _msgdef(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\n"
        "float64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\n"
        "sensor_msgs/RegionOfInterest roi\n", ("sensor_msgs/RegionOfInterest", _ROI)),
    "sensor_msgs/msg/NavSatFix": _msgdef(
        "uint8 COVARIANCE_TYPE_UNKNOWN=0\nuint8 COVARIANCE_TYPE_APPROXIMATED=1\n"
        "uint8 COVARIANCE_TYPE_DIAGONAL_KNOWN=2\nuint8 COVARIANCE_TYPE_KNOWN=3\n"
        "std_msgs/Header header\nsensor_msgs/NavSatStatus status\nfloat64 latitude\nfloat64 longitude\n"
        "float64 altitude\nfloat64[9] position_covariance\nuint8 position_covariance_type\n",
        ("sensor_msgs/NavSatStatus", _NAVSATSTATUS)),
    "sensor_msgs/msg/Imu": _msgdef(
        "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
        "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
        "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n",
        ("geometry_msgs/Quaternion", _QUAT), ("geometry_msgs/Vector3", _VEC3)),
    "nav_msgs/msg/Odometry": _msgdef(
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
        "geometry_msgs/TwistWithCovariance twist\n",
        ("geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose pose\nfloat64[36] covariance\n"),
        ("geometry_msgs/Pose", "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"),
        ("geometry_msgs/Point", _VEC3), ("geometry_msgs/Quaternion", _QUAT),
        ("geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist twist\nfloat64[36] covariance\n"),
        ("geometry_msgs/Twist", _TWIST), ("geometry_msgs/Vector3", _VEC3)),
    "geometry_msgs/msg/TwistStamped": _msgdef("std_msgs/Header header\ngeometry_msgs/Twist twist\n",
                                              ("geometry_msgs/Twist", _TWIST), ("geometry_msgs/Vector3", _VEC3)),
}


def _stamp(t_ns: int) -> dict:
    return {"sec": int(t_ns // 1_000_000_000), "nanosec": int(t_ns % 1_000_000_000)}


class DriveWriter:
    """Write camera, intrinsics, GNSS and IMU messages to an MCAP file.

    ``encoding`` is ``"ros2"`` (sensor_msgs, CDR), ``"protobuf"`` (Foxglove schemas) or
    ``"json"`` (Foxglove schemas as JSON). ``stamp_ns`` is the header stamp; ``log_ns`` the
    logger's receive time (defaults to the stamp). ``summary=False`` (JSON only) writes no
    summary section or index, as some loggers do. Use as a context manager.
    """

    def __init__(self, path: str | Path, encoding: str = "ros2", chunk_size: int = 1024 * 1024,
                 compression: str = "zstd", topics: dict[str, str] | None = None, summary: bool = True):
        from mcap.writer import CompressionType

        self.path = Path(path)
        self.encoding = encoding
        self.topics = {"image": "/camera/image/compressed", "camera_info": "/camera/camera_info",
                       "gnss": "/gnss/fix", "imu": "/imu/data", "odometry": "/odom", "raw_image": "/camera/image_raw"} | (topics or {})
        self._f = open(self.path, "wb")  # noqa: SIM115 -- the writer owns it; close() and __exit__ close it
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        self._schemas: dict[object, object] = {}  # datatype (or ("copy", name)) -> schema
        self._channels: dict[object, int] = {}
        self._seq = 0
        if encoding == "ros2":
            from mcap_ros2.writer import Writer

            self._w = Writer(self._f, chunk_size=chunk_size, compression=comp)
        elif encoding == "protobuf":
            from mcap_protobuf.writer import Writer

            self._w = Writer(self._f, chunk_size=chunk_size, compression=comp)
        elif encoding == "json":
            from mcap.writer import IndexType, Writer

            lean = {} if summary else {"index_types": IndexType.NONE, "repeat_channels": False, "repeat_schemas": False,
                                       "use_statistics": False, "use_summary_offsets": False}
            self._w = Writer(self._f, chunk_size=chunk_size, compression=comp, **lean)
            self._w.start(profile="", library="geoloc_studio")
        else:
            raise ValueError(f"unknown encoding {encoding!r}")

    def __enter__(self) -> DriveWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._f.closed:
            return
        self._w.finish()
        self._f.close()

    # -- low level ---------------------------------------------------------------------------
    def copy_message(self, schema, channel, message) -> None:
        """Copy a message record read from another MCAP (``mcap.records`` Schema, Channel,
        Message) as it is: what a tool adding a topic to a recording does (ros2 encoding only)."""
        if self.encoding != "ros2":
            raise ValueError("copying messages needs the ros2 encoding")
        mcap = self._w._writer  # the mcap writer under mcap_ros2's: raw records need it
        key = ("copy", channel.topic)
        if key not in self._channels:
            sid = self._schemas.get(("copy", schema.name))
            if sid is None:
                sid = self._schemas[("copy", schema.name)] = mcap.register_schema(schema.name, schema.encoding,
                                                                                   schema.data)
            self._channels[key] = mcap.register_channel(channel.topic, channel.message_encoding, sid,
                                                        dict(channel.metadata))
        mcap.add_message(self._channels[key], log_time=message.log_time, data=message.data,
                         publish_time=message.publish_time, sequence=message.sequence)

    def _ros2(self, topic: str, datatype: str, msg: dict, stamp_ns: int, log_ns: int | None) -> None:
        if datatype not in self._schemas:
            self._schemas[datatype] = self._w.register_msgdef(datatype, ROS2_MSGDEFS[datatype])
        self._seq += 1
        self._w.write_message(topic, self._schemas[datatype], msg, log_time=int(log_ns if log_ns is not None else stamp_ns),
                              publish_time=int(stamp_ns), sequence=self._seq)

    def _proto(self, topic: str, msg, stamp_ns: int, log_ns: int | None) -> None:
        self._w.write_message(topic, msg, log_time=int(log_ns if log_ns is not None else stamp_ns),
                              publish_time=int(stamp_ns))

    def _json(self, topic: str, schema_name: str, msg: dict, stamp_ns: int, log_ns: int | None) -> None:
        if topic not in self._channels:
            if schema_name not in self._schemas:
                self._schemas[schema_name] = self._w.register_schema(schema_name, "jsonschema",
                                                                     json.dumps({"type": "object"}).encode())
            self._channels[topic] = self._w.register_channel(topic, "json", self._schemas[schema_name])
        self._seq += 1
        self._w.add_message(self._channels[topic], log_time=int(log_ns if log_ns is not None else stamp_ns),
                            data=json.dumps(msg).encode(), publish_time=int(stamp_ns), sequence=self._seq)

    def _proto_time(self, t_ns: int):
        from google.protobuf.timestamp_pb2 import Timestamp

        return Timestamp(seconds=int(t_ns // 1_000_000_000), nanos=int(t_ns % 1_000_000_000))

    @staticmethod
    def _json_time(t_ns: int) -> dict:
        return {"sec": int(t_ns // 1_000_000_000), "nsec": int(t_ns % 1_000_000_000)}

    # -- messages ----------------------------------------------------------------------------
    def compressed_image(self, stamp_ns: int, data: bytes, fmt: str = "jpeg", frame_id: str = "camera",
                         log_ns: int | None = None, topic: str | None = None) -> None:
        topic = topic or self.topics["image"]
        if self.encoding == "ros2":
            self._ros2(topic, "sensor_msgs/msg/CompressedImage",
                       {"header": {"stamp": _stamp(stamp_ns), "frame_id": frame_id}, "format": fmt, "data": data},
                       stamp_ns, log_ns)
        elif self.encoding == "protobuf":
            from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

            self._proto(topic, CompressedImage(timestamp=self._proto_time(stamp_ns), frame_id=frame_id, data=data,
                                               format=fmt), stamp_ns, log_ns)
        else:
            self._json(topic, "foxglove.CompressedImage",
                       {"timestamp": self._json_time(stamp_ns), "frame_id": frame_id,
                        "data": base64.b64encode(data).decode(), "format": fmt}, stamp_ns, log_ns)

    def raw_image(self, stamp_ns: int, rgb: np.ndarray, frame_id: str = "camera", log_ns: int | None = None,
                  topic: str | None = None) -> None:
        topic = topic or self.topics["raw_image"]
        h, w = rgb.shape[:2]
        data = np.ascontiguousarray(rgb, np.uint8).tobytes()
        if self.encoding == "ros2":
            self._ros2(topic, "sensor_msgs/msg/Image",
                       {"header": {"stamp": _stamp(stamp_ns), "frame_id": frame_id}, "height": h, "width": w,
                        "encoding": "rgb8", "is_bigendian": 0, "step": 3 * w, "data": data}, stamp_ns, log_ns)
        elif self.encoding == "protobuf":
            from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

            self._proto(topic, RawImage(timestamp=self._proto_time(stamp_ns), frame_id=frame_id, width=w, height=h,
                                        encoding="rgb8", step=3 * w, data=data), stamp_ns, log_ns)
        else:
            self._json(topic, "foxglove.RawImage",
                       {"timestamp": self._json_time(stamp_ns), "frame_id": frame_id, "width": w, "height": h,
                        "encoding": "rgb8", "step": 3 * w, "data": base64.b64encode(data).decode()}, stamp_ns, log_ns)

    def camera_info(self, stamp_ns: int, K: np.ndarray, width: int, height: int, D: Sequence[float] = (0, 0, 0, 0, 0),
                    frame_id: str = "camera", log_ns: int | None = None) -> None:
        topic = self.topics["camera_info"]
        K = np.asarray(K, float)
        P = np.hstack([K, np.zeros((3, 1))])
        R = np.eye(3)
        if self.encoding == "ros2":
            self._ros2(topic, "sensor_msgs/msg/CameraInfo",
                       {"header": {"stamp": _stamp(stamp_ns), "frame_id": frame_id}, "height": height, "width": width,
                        "distortion_model": "plumb_bob", "d": [float(v) for v in D], "k": K.ravel().tolist(),
                        "r": R.ravel().tolist(), "p": P.ravel().tolist(), "binning_x": 0, "binning_y": 0,
                        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}},
                       stamp_ns, log_ns)
        else:
            fields = {"frame_id": frame_id, "width": width, "height": height, "distortion_model": "plumb_bob",
                      "D": [float(v) for v in D], "K": K.ravel().tolist(), "R": R.ravel().tolist(),
                      "P": P.ravel().tolist()}
            if self.encoding == "protobuf":
                from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration

                self._proto(topic, CameraCalibration(timestamp=self._proto_time(stamp_ns), **fields), stamp_ns, log_ns)
            else:
                self._json(topic, "foxglove.CameraCalibration", {"timestamp": self._json_time(stamp_ns)} | fields,
                           stamp_ns, log_ns)

    def navsat_fix(self, stamp_ns: int, lat_deg: float, lon_deg: float, alt_m: float, status: int,
                   covariance_m2: Sequence[float], service: int = 1 | 2 | 8, frame_id: str = "gnss",
                   log_ns: int | None = None) -> None:
        """A GNSS fix; ``status`` as NavSatStatus (-1 no fix, 0 fix, 1 SBAS, 2 GBAS/RTK).

        Foxglove's LocationFix has no status field: a no-fix is written with an unknown
        covariance type, which the reader maps back to no fix.
        """
        topic = self.topics["gnss"]
        cov = [float(v) for v in covariance_m2]
        if self.encoding == "ros2":
            self._ros2(topic, "sensor_msgs/msg/NavSatFix",
                       {"header": {"stamp": _stamp(stamp_ns), "frame_id": frame_id},
                        "status": {"status": int(status), "service": int(service)}, "latitude": float(lat_deg),
                        "longitude": float(lon_deg), "altitude": float(alt_m), "position_covariance": cov,
                        "position_covariance_type": 0 if status < 0 else 2}, stamp_ns, log_ns)
        else:
            ctype = 0 if status < 0 else 2
            if self.encoding == "protobuf":
                from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix

                self._proto(topic, LocationFix(timestamp=self._proto_time(stamp_ns), frame_id=frame_id,
                                               latitude=float(lat_deg), longitude=float(lon_deg), altitude=float(alt_m),
                                               position_covariance=cov, position_covariance_type=ctype),
                            stamp_ns, log_ns)
            else:
                self._json(topic, "foxglove.LocationFix",
                           {"timestamp": self._json_time(stamp_ns), "frame_id": frame_id, "latitude": float(lat_deg),
                            "longitude": float(lon_deg), "altitude": float(alt_m), "position_covariance": cov,
                            "position_covariance_type": ctype}, stamp_ns, log_ns)

    def imu(self, stamp_ns: int, quat_xyzw: Sequence[float], gyro_rad_s: Sequence[float],
            accel_m_s2: Sequence[float], frame_id: str = "imu", log_ns: int | None = None) -> None:
        """An IMU sample (ROS 2 only: Foxglove has no IMU schema)."""
        if self.encoding != "ros2":
            raise ValueError("IMU messages need the ros2 encoding")
        q = [float(v) for v in quat_xyzw]
        self._ros2(self.topics["imu"], "sensor_msgs/msg/Imu",
                   {"header": {"stamp": _stamp(stamp_ns), "frame_id": frame_id},
                    "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
                    "orientation_covariance": [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-3],
                    "angular_velocity": dict(zip("xyz", map(float, gyro_rad_s))),
                    "angular_velocity_covariance": [1e-6, 0, 0, 0, 1e-6, 0, 0, 0, 1e-6],
                    "linear_acceleration": dict(zip("xyz", map(float, accel_m_s2))),
                    "linear_acceleration_covariance": [1e-3, 0, 0, 0, 1e-3, 0, 0, 0, 1e-3]}, stamp_ns, log_ns)

    def odometry(self, stamp_ns: int, position_m: Sequence[float], quat_xyzw: Sequence[float],
                 linear_m_s: Sequence[float], angular_rad_s: Sequence[float], pose_var: Sequence[float] = (0.0,) * 6,
                 twist_var: Sequence[float] = (0.0,) * 6, frame_id: str = "odom", child_frame_id: str = "base_link",
                 log_ns: int | None = None, topic: str | None = None) -> None:
        """A nav_msgs/Odometry (ROS 2 only): pose in ``frame_id``, twist in ``child_frame_id``;
        ``pose_var`` / ``twist_var`` are the diagonals (x, y, z, roll, pitch, yaw) of the 6x6 covariances."""
        if self.encoding != "ros2":
            raise ValueError("odometry messages need the ros2 encoding")
        q = [float(v) for v in quat_xyzw]

        def cov(diag):
            c = [0.0] * 36
            for i, v in enumerate(diag):
                c[7 * i] = float(v)
            return c
        self._ros2(topic or self.topics["odometry"], "nav_msgs/msg/Odometry",
                   {"header": {"stamp": _stamp(stamp_ns), "frame_id": frame_id}, "child_frame_id": child_frame_id,
                    "pose": {"pose": {"position": dict(zip("xyz", map(float, position_m))),
                                      "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}},
                             "covariance": cov(pose_var)},
                    "twist": {"twist": {"linear": dict(zip("xyz", map(float, linear_m_s))),
                                        "angular": dict(zip("xyz", map(float, angular_rad_s)))},
                              "covariance": cov(twist_var)}}, stamp_ns, log_ns)

    def twist(self, stamp_ns: int, linear_m_s: Sequence[float], angular_rad_s: Sequence[float],
              frame_id: str = "base_link", log_ns: int | None = None, topic: str | None = None) -> None:
        """A geometry_msgs/TwistStamped (ROS 2 only): the vehicle's velocity in its own frame."""
        if self.encoding != "ros2":
            raise ValueError("twist messages need the ros2 encoding")
        self._ros2(topic or self.topics.get("twist", "/vehicle/twist"), "geometry_msgs/msg/TwistStamped",
                   {"header": {"stamp": _stamp(stamp_ns), "frame_id": frame_id},
                    "twist": {"linear": dict(zip("xyz", map(float, linear_m_s))),
                              "angular": dict(zip("xyz", map(float, angular_rad_s)))}}, stamp_ns, log_ns)
