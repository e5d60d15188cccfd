"""rosbag2 I/O for wrist recordings with ``rosbags`` (no rclpy).

A bag holds ``/wrist/pose`` (``geometry_msgs/msg/PoseStamped``) and ``/wrist/ground_truth``
(``std_msgs/msg/String``: the class label at a movement's onset, ``""`` at its end). Bag time is
the header stamp in ns. Bags are written as rosbag2 version 9 (sqlite3 unless asked for mcap);
reading accepts either storage.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from .dataset import write_movement
from .synth import Recording, continuous_stream

POSE_TOPIC = "/wrist/pose"
TRUTH_TOPIC = "/wrist/ground_truth"
POSE_TYPE = "geometry_msgs/msg/PoseStamped"
STRING_TYPE = "std_msgs/msg/String"
STAMP0_NS = 1_700_000_000 * 10**9  # a realistic epoch for the first header stamp
NS = 10**9


@cache
def typestore() -> Typestore:
    """The ROS 2 Jazzy typestore used for (de)serialisation."""
    return get_typestore(Stores.ROS2_JAZZY)


@dataclass
class PoseRecord:
    """One pose message: header stamp (ns), frame, position (m), the CDR bytes as stored and
    the bag time (ns) it was recorded at."""

    stamp_ns: int
    frame_id: str
    xyz: np.ndarray  # (3,)
    raw: bytes
    bag_ns: int = 0


@dataclass
class BagData:
    """The wrist poses (in recorded order) and ground-truth events (bag time ns, label) of a bag."""

    path: Path
    poses: list[PoseRecord]
    ground_truth: list[tuple[int, str]] = field(default_factory=list)
    pose_topic: str = POSE_TOPIC

    @property
    def stamps_ns(self) -> np.ndarray:
        """Header stamps of all poses (ns, int64)."""
        return np.array([p.stamp_ns for p in self.poses], dtype=np.int64)

    @property
    def xyz(self) -> np.ndarray:
        """Positions of all poses, (n, 3)."""
        return np.array([p.xyz for p in self.poses], dtype=float).reshape(-1, 3)


def pose_bytes(stamp_ns: int, xyz: np.ndarray, frame_id: str = "world") -> bytes:
    """CDR bytes of a PoseStamped at ``xyz`` with identity orientation."""
    ts = typestore()
    types = ts.types
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=stamp_ns // NS, nanosec=stamp_ns % NS),
        frame_id=frame_id,
    )
    pose = types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=float(xyz[0]), y=float(xyz[1]),
                                                   z=float(xyz[2])),
        orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    return bytes(ts.serialize_cdr(types[POSE_TYPE](header=header, pose=pose), POSE_TYPE))


def _string_bytes(text: str) -> bytes:
    ts = typestore()
    return bytes(ts.serialize_cdr(ts.types[STRING_TYPE](data=text), STRING_TYPE))


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()


def write_bag(path: str | Path, stream: Recording, frame_id: str = "world",
              stamp0_ns: int = STAMP0_NS, force: bool = False,
              storage: str = "sqlite3") -> None:
    """Write a stream as a rosbag2 (version 9) folder, atomically; refuse to overwrite.

    ``storage`` is ``"sqlite3"`` or ``"mcap"``.
    """
    path = Path(path)
    if stamp0_ns <= 0:
        raise ValueError(f"stamp0_ns must be a positive epoch in ns, got {stamp0_ns}")
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}.get(storage)
    if plugin is None:
        raise ValueError(f"unknown storage {storage!r}; use 'sqlite3' or 'mcap'")
    if (path.exists() or path.is_symlink()) and not force:
        raise FileExistsError(f"{path}: bag exists; pass force=True to overwrite it")
    stamps = [stamp0_ns + round(t * NS) for t in np.asarray(stream.t, dtype=float)]
    events = sorted(
        [(stamp0_ns + round(a * NS), label) for a, _, label in stream.segments]
        + [(stamp0_ns + round(b * NS), "") for _, b, _ in stream.segments]
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        tmp_bag = tmp_dir / path.name
        ts = typestore()
        with Writer(tmp_bag, version=9, storage_plugin=plugin) as writer:
            pose_conn = writer.add_connection(POSE_TOPIC, POSE_TYPE, typestore=ts)
            truth_conn = writer.add_connection(TRUTH_TOPIC, STRING_TYPE, typestore=ts)
            k = 0
            for stamp, xyz in zip(stamps, stream.xyz):
                while k < len(events) and events[k][0] <= stamp:
                    writer.write(truth_conn, events[k][0], _string_bytes(events[k][1]))
                    k += 1
                writer.write(pose_conn, stamp, pose_bytes(stamp, xyz, frame_id))
            for stamp, label in events[k:]:
                writer.write(truth_conn, stamp, _string_bytes(label))
        if path.exists() or path.is_symlink():
            _remove(path)
        tmp_bag.rename(path)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)


class BagReadError(ValueError):
    """A bag that cannot be read: one line naming it and the reason."""


def _one_line(path: Path, exc: Exception) -> str:
    """``path: cannot read bag: reason`` on one line (rosbags' YAML errors span several)."""
    reason = " ".join(str(exc).split()) or type(exc).__name__
    if len(reason) > 200:
        reason = reason[:197] + "..."
    kind = "" if type(exc).__name__ == "ReaderError" else f" ({type(exc).__name__})"
    return f"{path}: cannot read bag{kind}: {reason}"


def _no_pose_topic(reader: Reader, path: Path, pose_topic: str) -> str:
    poses = sorted(c.topic for c in reader.connections if c.msgtype == POSE_TYPE)
    if not poses:
        topics = ", ".join(f"{c.topic} ({c.msgtype})" for c in reader.connections) or "none"
        return f"{path}: no {POSE_TYPE} topic in the bag (topics: {topics})"
    return f"{path}: no topic {pose_topic} (PoseStamped topics: {', '.join(poses)})"


def _connections(reader: Reader, path: Path, topic: str, msgtype: str) -> list[Connection]:
    conns = [c for c in reader.connections if c.topic == topic]
    wrong = sorted({c.msgtype for c in conns if c.msgtype != msgtype})
    if wrong:
        raise ValueError(f"{path}: topic {topic} has type {', '.join(wrong)}, expected {msgtype}")
    return conns


def read_bag(path: str | Path, pose_topic: str = POSE_TOPIC,
             truth_topic: str = TRUTH_TOPIC) -> BagData:
    """Read the poses and ground truth of a bag (sqlite3 or mcap)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such bag")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise ValueError(f"{path}: not a rosbag2 folder: no metadata.yaml in it")
    ts = typestore()
    poses: list[PoseRecord] = []
    truth: list[tuple[int, str]] = []
    try:
        with Reader(path) as reader:
            pose_conns = _connections(reader, path, pose_topic, POSE_TYPE)
            if not pose_conns:
                raise ValueError(_no_pose_topic(reader, path, pose_topic))
            truth_conns = _connections(reader, path, truth_topic, STRING_TYPE)
            for conn, bag_ns, raw in reader.messages(connections=pose_conns + truth_conns):
                msg = ts.deserialize_cdr(raw, conn.msgtype)
                if conn.topic == truth_topic:
                    truth.append((int(bag_ns), str(msg.data)))
                    continue
                stamp = int(msg.header.stamp.sec) * NS + int(msg.header.stamp.nanosec)
                p = msg.pose.position
                poses.append(PoseRecord(stamp, str(msg.header.frame_id),
                                        np.array([p.x, p.y, p.z], dtype=float), bytes(raw),
                                        int(bag_ns)))
    except BagReadError:
        raise
    except ValueError as exc:
        if str(exc).startswith(f"{path}: "):  # ours, already one line naming the bag
            raise
        raise BagReadError(_one_line(path, exc)) from None
    except Exception as exc:  # rosbags, sqlite3, YAML, a truncated or garbage file
        raise BagReadError(_one_line(path, exc)) from None
    # In recorded order (bag time), not by header stamp: a bag of a replay played twice has
    # stamps that go back in time, and the segmenter must see them as they came (a time reset).
    poses.sort(key=lambda r: r.bag_ns)
    truth.sort(key=lambda e: e[0])
    return BagData(path=path, poses=poses, ground_truth=truth, pose_topic=pose_topic)


def labelled_segments(bag: BagData) -> list[tuple[int, int, str]]:
    """(onset ns, end ns, label) of each labelled movement; unmatched events are errors."""
    segments: list[tuple[int, int, str]] = []
    open_: tuple[int, str] | None = None
    for stamp, label in bag.ground_truth:
        if label:
            if open_ is not None:
                raise ValueError(f"{bag.path}: label {label!r} at bag time {stamp} ns starts "
                                 f"before {open_[1]!r} from {open_[0]} ns has ended")
            open_ = (stamp, label)
        elif open_ is None:
            raise ValueError(f"{bag.path}: end marker at bag time {stamp} ns without a start")
        else:
            segments.append((open_[0], stamp, open_[1]))
            open_ = None
    if open_ is not None:
        raise ValueError(f"{bag.path}: label {open_[1]!r} at bag time {open_[0]} ns has no end")
    return segments


def extract(bag_path: str | Path, out_dir: str | Path, force: bool = False,
            person: str | None = None, pose_topic: str = POSE_TOPIC) -> list[Path]:
    """Cut each labelled movement into ``out_dir/<label>/<person>_<NNN>.csv`` (t from 0).

    ``person`` defaults to the bag's stem, with ``_`` replaced by ``-`` (the dataset layout
    reads the person as the part of the file name before the first ``_``).
    """
    bag_path, out_dir = Path(bag_path), Path(out_dir)
    person = (person if person is not None else bag_path.stem).replace("_", "-")
    if not person or "/" in person or person.startswith("."):
        raise ValueError(f"{person!r} is not a usable person name")
    if not force and out_dir.exists() and any(out_dir.iterdir()):
        raise FileExistsError(f"{out_dir}: not empty; pass force=True to write into it")
    bag = read_bag(bag_path, pose_topic=pose_topic)
    segments = labelled_segments(bag)
    order = np.argsort(bag.stamps_ns, kind="stable")  # poses come in recorded order
    stamps, xyz = bag.stamps_ns[order], bag.xyz[order]
    counters: dict[str, int] = {}
    written: list[Path] = []
    for onset, end, label in segments:
        if "/" in label or label.startswith(".") or label != label.strip():
            raise ValueError(f"{bag_path}: label {label!r} at bag time {onset} ns cannot be a "
                             "class folder name")
        lo, hi = np.searchsorted(stamps, onset, "left"), np.searchsorted(stamps, end, "right")
        if hi - lo < 3:
            raise ValueError(f"{bag_path}: movement {label!r} at bag time {onset} ns has "
                             f"{hi - lo} pose(s), a movement needs at least 3")
        k = counters.get(label, 0)
        counters[label] = k + 1
        target = out_dir / label / f"{person}_{k:03d}.csv"
        write_movement(target, (stamps[lo:hi] - stamps[lo]) / NS, xyz[lo:hi])
        written.append(target)
    return written


def synth_bag(path: str | Path, seed: int, movements_per_class: int,
              force: bool = False) -> Recording:
    """Write a synthetic continuous wrist bag; return the stream it holds."""
    stream = continuous_stream(seed, movements_per_class)
    write_bag(path, stream, force=force)
    return stream
