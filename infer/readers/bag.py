"""RealSense ``.bag`` (ROS 1) through rosbags: the depth stream's sensor_msgs/Image messages, the
intrinsics from its sensor_msgs/CameraInfo, the depth unit from RealSense's ``Depth Units`` option.

RealSense writes ``/device_0/sensor_<i>/Depth_0/image/data``, ``.../Depth_0/info/camera_info`` and
``/device_0/sensor_<i>/option/Depth Units/value``; any other bag with one 16-bit Image topic and a
CameraInfo topic (a ROS driver's ``/camera/depth/image_rect_raw``) reads the same way.
"""

from __future__ import annotations

from bisect import bisect_left
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Reader, Writer
from rosbags.rosbag1.reader import ReaderError
from rosbags.typesys import Stores, get_typestore

from infer.readers.base import Recording, check_frames
from synth.camera import Intrinsics

IMAGE, INFO, FLOAT = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo", "std_msgs/msg/Float32"
DEPTH_TOPIC = "/device_0/sensor_0/Depth_0/image/data"
INFO_TOPIC = "/device_0/sensor_0/Depth_0/info/camera_info"
UNITS_TOPIC = "/device_0/sensor_0/option/Depth Units/value"
ENCODINGS = ("16UC1", "mono16", "z16", "Z16")


def _typestore():
    return get_typestore(Stores.ROS1_NOETIC)


def _pick(path: Path, conns, msgtype: str, prefer: str) -> list:
    found = [c for c in conns if c.msgtype == msgtype]
    return sorted(found, key=lambda c: ("depth" not in c.topic.lower(), c.topic != prefer, c.topic))


def _intrinsics(path: Path, reader: Reader, ts, conns, shape: tuple[int, int]) -> Intrinsics | None:
    for conn in _pick(path, conns, INFO, INFO_TOPIC):
        for _, _, raw in reader.messages(connections=[conn]):
            m = ts.deserialize_ros1(raw, INFO)
            if (m.height, m.width) == shape and m.K[0] > 0:
                return Intrinsics(float(m.K[0]), float(m.K[4]), float(m.K[2]), float(m.K[5]), m.width, m.height)
            break
    return None


def _depth_scale(reader: Reader, ts, conns) -> float:
    """mm per stored unit: RealSense's Depth Units (metres per unit; default 0.001 m = 1 mm)."""
    for conn in conns:
        if conn.msgtype == FLOAT and conn.topic.endswith("Depth Units/value"):
            for _, _, raw in reader.messages(connections=[conn]):
                return round(1000.0 * float(ts.deserialize_ros1(raw, FLOAT).data), 6)  # a float32 on disk
    return 1.0


class Bag(Recording):
    """Frames by index through the bag's own message index (no scan of the data on open);
    timestamps are the messages' record times."""

    def __init__(self, path: Path):
        self.path, self.ts = path, _typestore()
        try:
            self.reader = Reader(path)
            self.reader.open()
        except (ReaderError, OSError) as err:
            raise ValueError(f"{path}: not a readable ROS 1 bag ({err})") from None
        conns = self.reader.connections
        images = _pick(path, conns, IMAGE, DEPTH_TOPIC)
        if not images:
            raise ValueError(f"{path}: no sensor_msgs/Image topic; topics are {sorted({c.topic for c in conns})}")
        self.conn = images[0]
        self.times = [e.time for e in self.reader.indexes[self.conn.id]]
        if not self.times:
            raise ValueError(f"{path}: topic {self.conn.topic} has no messages")
        first = self._decode(next(self.reader.messages(connections=[self.conn]))[2], check_shape=False)
        self.shape = first.shape
        self.timestamps = (np.array(self.times, np.int64) - self.times[0]) * 1e-9
        self.intrinsics = _intrinsics(path, self.reader, self.ts, conns, self.shape)
        self.scale = _depth_scale(self.reader, self.ts, conns)

    def __len__(self) -> int:
        return len(self.times)

    def _decode(self, raw: bytes, check_shape: bool = True) -> np.ndarray:
        m = self.ts.deserialize_ros1(raw, IMAGE)
        if m.encoding not in ENCODINGS:
            raise ValueError(f"{self.path}: topic {self.conn.topic} has encoding {m.encoding!r}; expected 16-bit depth ({', '.join(ENCODINGS)})")
        rows = np.frombuffer(m.data, ">u2" if m.is_bigendian else "<u2").reshape(m.height, m.step // 2)
        img = rows[:, : m.width]
        if check_shape and img.shape != self.shape:
            raise ValueError(f"{self.path}: a frame of {m.width}x{m.height}, expected {self.shape[1]}x{self.shape[0]}")
        return img

    def _read(self, start: int, stop: int) -> np.ndarray:
        out = np.empty((stop - start, *self.shape), np.uint16)
        skip = start - bisect_left(self.times, self.times[start])  # messages sharing the first time
        msgs = self.reader.messages(connections=[self.conn], start=self.times[start], stop=self.times[stop - 1] + 1)
        i = -skip
        try:
            for _, _, raw in msgs:
                if i >= 0:
                    out[i] = self._decode(raw)
                i += 1
                if i == stop - start:
                    break
        except ReaderError as err:
            raise ValueError(f"{self.path}: {err}") from None
        if self.scale != 1.0:
            out = np.clip(np.round(out * self.scale), 0, 65535).astype(np.uint16)
        return out

    def close(self) -> None:
        self.reader.close()


def write_bag(path: Path, frames: np.ndarray, k: Intrinsics | None, timestamps: np.ndarray | None = None,
              units_m: float = 0.001) -> Path:
    """A RealSense-layout ROS 1 bag: depth Image (16UC1) per frame, one CameraInfo, Depth Units."""
    frames = check_frames(path, frames)
    ts = _typestore()
    types = ts.types
    stamps = np.arange(len(frames)) / 30.0 if timestamps is None else np.asarray(timestamps)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        path.unlink()

    def header(t_ns: int):
        return types["std_msgs/msg/Header"](seq=0, stamp=types["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9),
                                            frame_id="depth")

    t0 = 10**18  # RealSense bags start at the capture's wall-clock time
    h, w = frames.shape[1:]
    with Writer(path) as writer:
        c_units = writer.add_connection(UNITS_TOPIC, FLOAT, typestore=ts)
        writer.write(c_units, t0, ts.serialize_ros1(types[FLOAT](data=units_m), FLOAT))
        if k is not None:
            c_info = writer.add_connection(INFO_TOPIC, INFO, typestore=ts)
            kk = np.array([k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1], np.float64)
            p = np.array([k.fx, 0, k.cx, 0, 0, k.fy, k.cy, 0, 0, 0, 1, 0], np.float64)
            info = types[INFO](header=header(t0), height=h, width=w, distortion_model="plumb_bob", D=np.zeros(5), K=kk,
                               R=np.eye(3).ravel(), P=p, binning_x=0, binning_y=0,
                               roi=types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
            writer.write(c_info, t0, ts.serialize_ros1(info, INFO))
        c_img = writer.add_connection(DEPTH_TOPIC, IMAGE, typestore=ts)
        for f, s in zip(frames, stamps, strict=True):
            t = t0 + int(round(s * 1e9))
            data = np.frombuffer(f.astype("<u2").tobytes(), np.uint8)
            msg = types[IMAGE](header=header(t), height=h, width=w, encoding="16UC1", is_bigendian=0, step=2 * w, data=data)
            writer.write(c_img, t, ts.serialize_ros1(msg, IMAGE))
    return path
