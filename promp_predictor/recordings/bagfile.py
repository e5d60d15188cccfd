"""rosbag2 I/O for wrist recordings with ``rosbags`` (no rclpy).

A bag holds one pose topic (``geometry_msgs/msg/PoseStamped``; ``/wrist/pose`` in the bags this
project writes, any name in a user's recording, e.g. ``/vrpn_mocap/wrist/pose``) and optionally
``/wrist/ground_truth`` (``std_msgs/msg/String``: the class label at a movement's onset, ``""`` at
its end). Ground-truth bag time is the header stamp of the poses in ns. Bags are written as
rosbag2 version 9 (sqlite3 unless asked for mcap); reading accepts either storage.
"""

from __future__ import annotations

import re
import shutil
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from promp_predictor.constants import NS, STAMP0_NS
from promp_predictor.core.dataset import MIN_SAMPLES, check_class_name, write_movement
from promp_predictor.core.params import DEFAULT_PARAMS
from promp_predictor.core.synth import Recording, continuous_stream
from promp_predictor.online.passes import counted, unrolled

POSE_TOPIC = "/wrist/pose"
TRUTH_TOPIC = "/wrist/ground_truth"
POSE_TYPE = "geometry_msgs/msg/PoseStamped"
STRING_TYPE = "std_msgs/msg/String"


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
    bag_ns: int = 0  # bag (receive) time; 0 when unknown


@dataclass
class BagData:
    """The wrist poses (in recorded order) and ground-truth events (bag time ns, label) of a bag."""

    path: Path
    poses: list[PoseRecord]
    ground_truth: list[tuple[int, str]] = field(default_factory=list)
    pose_topic: str = POSE_TOPIC
    storage: str = "sqlite3"
    has_truth: bool = False  # the bag has a ground-truth topic (possibly empty)

    @property
    def stamps_ns(self) -> np.ndarray:
        """Header stamps of all poses (ns, int64)."""
        return np.array([p.stamp_ns for p in self.poses], dtype=np.int64)

    @property
    def xyz(self) -> np.ndarray:
        """Positions of all poses, (n, 3)."""
        return np.array([p.xyz for p in self.poses], dtype=float).reshape(-1, 3)

    def triples(self) -> list[tuple[int, str, np.ndarray]]:
        """(stamp ns, frame, xyz) of each pose, as the segmenter and ``passes`` take them."""
        return [(p.stamp_ns, p.frame_id, p.xyz) for p in self.poses]

    def counted(self, frame: str = "") -> list[bool]:
        """``passes.counted`` of the poses: which are in the timeline of a node following
        ``frame`` (its ``frame_id``)."""
        return counted(self.triples(), frame)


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


_TOPIC_NAME = re.compile(r"/[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


def check_topic(name: str, truth: bool = True) -> None:
    """ValueError unless ``name`` is a fully qualified ROS topic name (``/a/b``: letters,
    digits and ``_``, no part starting with a digit) other than the ground-truth topic of a bag
    with ``truth``."""
    if not _TOPIC_NAME.fullmatch(name):
        raise ValueError(f"{name!r} is not a ROS topic name (e.g. /wrist/pose: '/'-separated "
                         "parts of letters, digits and '_', none starting with a digit)")
    if truth and name == TRUTH_TOPIC:
        raise ValueError(f"{name}: the ground-truth topic; the poses need another (or "
                         "--no-truth)")


# What a rosbag2 folder holds (its storage files, their SQLite journals and the metadata).
BAG_SUFFIXES = (".yaml", ".db3", ".mcap", ".db3-shm", ".db3-wal", ".db3-journal", ".zstd")


def is_bag_folder(path: Path) -> bool:
    """Whether ``path`` is a rosbag2 folder: a ``metadata.yaml`` and nothing but bag files."""
    return (path.is_dir() and (path / "metadata.yaml").is_file()
            and all(f.is_file() and f.name.endswith(BAG_SUFFIXES) for f in path.iterdir()))


def check_output(path: Path, force: bool) -> None:
    """FileExistsError unless a bag may be written at ``path``: nothing there, or a bag (or a
    symlink) and ``force``; never anything else (a dataset, a model file)."""
    if path.exists() and not path.is_symlink() and not is_bag_folder(path):
        raise FileExistsError(f"{path}: exists and is not a bag; not replacing it (a bag is "
                              "written as a new folder: name another)")
    if (path.exists() or path.is_symlink()) and not force:
        raise FileExistsError(f"{path}: bag exists; overwrite it with --force (force=True)")


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()


def _plugin(storage: str) -> StoragePlugin:
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}.get(storage)
    if plugin is None:
        raise ValueError(f"unknown storage {storage!r}; use 'sqlite3' or 'mcap'")
    return plugin


def _write_atomic(path: Path, force: bool, storage: str, pose_topic: str,
                  poses: Iterable[tuple[int, bytes]], events: list[tuple[int, str]] | None
                  ) -> None:
    """A bag of the (bag time ns, CDR bytes) ``poses`` on ``pose_topic`` and, unless ``events``
    is None, the ground-truth events (stamp ns, label), each before the first pose at or after
    its stamp. Written in a temporary folder and renamed; an existing bag needs ``force``."""
    plugin = _plugin(storage)
    check_output(path, force)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        tmp_bag = tmp_dir / path.name
        ts = typestore()
        with Writer(tmp_bag, version=9, storage_plugin=plugin) as writer:
            pose_conn = writer.add_connection(pose_topic, POSE_TYPE, typestore=ts)
            truth_conn = (None if events is None
                          else writer.add_connection(TRUTH_TOPIC, STRING_TYPE, typestore=ts))
            pending = list(events or [])
            k = 0
            for stamp, raw in poses:
                while k < len(pending) and pending[k][0] <= stamp:
                    writer.write(truth_conn, pending[k][0], _string_bytes(pending[k][1]))
                    k += 1
                writer.write(pose_conn, stamp, raw)
            for stamp, label in pending[k:]:
                writer.write(truth_conn, stamp, _string_bytes(label))
        if path.exists() or path.is_symlink():
            _remove(path)
        tmp_bag.rename(path)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)


def _events(segments: Iterable[tuple[int, int, str]]) -> list[tuple[int, str]]:
    """Ground-truth events of (onset ns, end ns, label) segments: the label, then ``""``."""
    return sorted([(a, label) for a, _, label in segments] + [(b, "") for _, b, _ in segments])


def write_bag(path: str | Path, stream: Recording, frame_id: str = "world",
              stamp0_ns: int = STAMP0_NS, force: bool = False,
              storage: str = "sqlite3", pose_topic: str = POSE_TOPIC,
              truth: bool = True) -> None:
    """Write a stream as a rosbag2 (version 9) folder, atomically; refuse to overwrite.

    ``storage`` is ``"sqlite3"`` or ``"mcap"``; the poses go on ``pose_topic``; ``truth``
    False leaves out the ground-truth topic (a bag as a user records it).
    """
    path = Path(path)
    if stamp0_ns <= 0:
        raise ValueError(f"stamp0_ns must be a positive epoch in ns, got {stamp0_ns}")
    _plugin(storage)
    stamps = [stamp0_ns + round(t * NS) for t in np.asarray(stream.t, dtype=float)]
    segments = [(stamp0_ns + round(a * NS), stamp0_ns + round(b * NS), label)
                for a, b, label in stream.segments]
    poses = ((stamp, pose_bytes(stamp, xyz, frame_id)) for stamp, xyz in zip(stamps, stream.xyz))
    _write_atomic(path, force, storage, pose_topic, poses, _events(segments) if truth else None)


def write_labelled_bag(path: str | Path, bag: BagData, segments: Sequence[tuple[int, int, str]],
                       force: bool = False, storage: str | None = None) -> None:
    """A copy of ``bag``'s poses (same topic, bytes and bag times) plus ``/wrist/ground_truth``
    for the (onset ns, end ns, label) ``segments`` in header-stamp time; atomic, no overwrite
    without ``force``. ``storage`` defaults to the input bag's."""
    path = Path(path)
    if path.resolve() == Path(bag.path).resolve():
        raise ValueError(f"{path}: the output bag cannot be the input bag")
    poses = sorted(((p.bag_ns or p.stamp_ns, p.raw) for p in bag.poses), key=lambda r: r[0])
    _write_atomic(path, force, storage or bag.storage, bag.pose_topic, poses, _events(segments))


def _topic_list(reader: Reader) -> str:
    return ", ".join(sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})) or "none"


def choose_pose_topic(reader: Reader, path: Path, topic: str | None = None) -> str:
    """``topic`` if it is a PoseStamped topic of the bag; None: the bag's only one. Anything
    else is a one-line ValueError naming the bag and listing what it holds."""
    types: dict[str, set[str]] = {}
    for conn in reader.connections:
        types.setdefault(conn.topic, set()).add(conn.msgtype)
    if topic:
        if topic not in types:
            raise ValueError(f"{path}: no topic {topic} (topics: {_topic_list(reader)})")
        wrong = sorted(types[topic] - {POSE_TYPE})
        if wrong:
            raise ValueError(f"{path}: topic {topic} has type {', '.join(wrong)}, expected "
                             f"{POSE_TYPE}")
        return topic
    found = sorted(t for t, kinds in types.items() if POSE_TYPE in kinds)
    if not found:
        raise ValueError(f"{path}: no {POSE_TYPE} topic (topics: {_topic_list(reader)})")
    if len(found) > 1:
        raise ValueError(f"{path}: several {POSE_TYPE} topics ({', '.join(found)}); choose one "
                         "with --topic")
    return found[0]
class BagReadError(ValueError):
    """A bag that cannot be read: one line naming it and the reason."""


def _one_line(path: Path, exc: Exception) -> str:
    """``path: cannot read bag: reason`` on one line (rosbags' YAML errors span several)."""
    reason = " ".join(str(exc).split()) or type(exc).__name__
    if len(reason) > 200:
        reason = reason[:197] + "..."
    kind = "" if type(exc).__name__ == "ReaderError" else f" ({type(exc).__name__})"
    return f"{path}: cannot read bag{kind}: {reason}"


def _connections(reader: Reader, path: Path, topic: str, msgtype: str) -> list[Connection]:
    conns = [c for c in reader.connections if c.topic == topic]
    wrong = sorted({c.msgtype for c in conns if c.msgtype != msgtype})
    if wrong:
        raise ValueError(f"{path}: topic {topic} has type {', '.join(wrong)}, expected {msgtype}")
    return conns


def bag_storage(path: Path) -> str:
    """``"mcap"`` or ``"sqlite3"``: the storage of a bag folder (or file)."""
    if path.suffix == ".mcap" or (path.is_dir() and any(path.glob("*.mcap"))):
        return "mcap"
    return "sqlite3"


def _existing_bag(path: str | Path) -> Path:
    """``path`` as a Path, if it is there and, as a folder, holds a metadata.yaml."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such bag")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise ValueError(f"{path}: not a rosbag2 folder: no metadata.yaml in it")
    return path


def read_bag(path: str | Path, pose_topic: str | None = None,
             truth_topic: str = TRUTH_TOPIC) -> BagData:
    """Read the poses and ground truth of a bag (sqlite3 or mcap).

    ``pose_topic`` None takes the bag's only PoseStamped topic (see ``choose_pose_topic``).
    """
    path = _existing_bag(path)
    ts = typestore()
    poses: list[PoseRecord] = []
    truth: list[tuple[int, str]] = []
    try:
        with Reader(path) as reader:
            topic = choose_pose_topic(reader, path, pose_topic)
            pose_conns = _connections(reader, path, topic, POSE_TYPE)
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
    poses.sort(key=lambda r: r.bag_ns)  # stable: equal bag times keep their order
    truth.sort(key=lambda e: e[0])
    return BagData(path=path, poses=poses, ground_truth=truth, pose_topic=topic,
                   storage=bag_storage(path), has_truth=bool(truth_conns))


def pose_count(path: str | Path, pose_topic: str | None = None) -> int:
    """How many poses the bag's pose topic holds, from its metadata (for progress bars)."""
    path = _existing_bag(path)
    try:
        with Reader(path) as reader:
            topic = choose_pose_topic(reader, path, pose_topic)
            return sum(c.msgcount for c in reader.connections if c.topic == topic)
    except ValueError as exc:
        if str(exc).startswith(f"{path}: "):
            raise
        raise BagReadError(_one_line(path, exc)) from None
    except Exception as exc:  # rosbags, sqlite3, YAML, a truncated or garbage file
        raise BagReadError(_one_line(path, exc)) from None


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


def person_name(bag_path: str | Path, person: str | None = None) -> str:
    """``person``, or the bag's stem, with ``_`` replaced by ``-`` (the dataset layout reads the
    person as the part of the file name before the first ``_``)."""
    name = (person if person is not None else Path(bag_path).stem).replace("_", "-")
    if not name or "/" in name or name.startswith("."):
        raise ValueError(f"{name!r} is not a usable person name")
    return name


def truth_movements(bag: BagData, max_gap_ns: int = round(DEFAULT_PARAMS["max_gap"] * NS),
                    frame: str = "") -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(label, t from 0 in s, xyz) of each movement of the bag's ground truth. A bag played
    more than once is read pass by pass (``passes``: the ground truth of its passes end to
    end, as ``label`` writes it). Poses the node would reject for what they are (a zero stamp,
    a position that is not finite, another frame than ``frame``, the node's ``frame_id``:
    ``passes.counted``) are left out."""
    counts = np.array(bag.counted(frame), dtype=bool)
    laid = np.array(unrolled(bag.stamps_ns.tolist(), max_gap_ns, counts.tolist()),
                    dtype=np.int64)[counts]
    order = np.argsort(laid, kind="stable")  # poses come in recorded order
    stamps, xyz = laid[order], bag.xyz[counts][order]
    out = []
    for onset, end, label in labelled_segments(bag):
        check_class_name(label, f"{bag.path}: label at bag time {onset} ns")
        lo, hi = np.searchsorted(stamps, onset, "left"), np.searchsorted(stamps, end, "right")
        if hi - lo < MIN_SAMPLES:
            raise ValueError(f"{bag.path}: movement {label!r} at bag time {onset} ns has "
                             f"{hi - lo} pose(s), a movement needs at least {MIN_SAMPLES}")
        out.append((label, (stamps[lo:hi] - stamps[lo]) / NS, xyz[lo:hi]))
    return out


def write_movements(out_dir: Path, person: str,
                    movements: Iterable[tuple[str, np.ndarray, np.ndarray]],
                    counters: dict[tuple[str, str], int] | None = None) -> list[Path]:
    """Write (label, t, xyz) movements as ``out_dir/<label>/<person>_<NNN>.csv``; ``counters``
    carries the numbering across calls."""
    counters = {} if counters is None else counters
    written = []
    for label, t, xyz in movements:
        k = counters.get((label, person), 0)
        counters[(label, person)] = k + 1
        target = out_dir / label / f"{person}_{k:03d}.csv"
        write_movement(target, t, xyz)
        written.append(target)
    return written


def extract(bag_path: str | Path, out_dir: str | Path, force: bool = False,
            person: str | None = None, pose_topic: str | None = None) -> list[Path]:
    """Cut each labelled movement into ``out_dir/<label>/<person>_<NNN>.csv`` (t from 0).

    ``person`` defaults to the bag's stem (see ``person_name``).
    """
    bag_path, out_dir = Path(bag_path), Path(out_dir)
    person = person_name(bag_path, person)
    if not force and out_dir.exists() and any(out_dir.iterdir()):
        raise FileExistsError(f"{out_dir}: not empty; write into it with --force (force=True)")
    bag = read_bag(bag_path, pose_topic=pose_topic)
    return write_movements(out_dir, person, truth_movements(bag))


def synth_bag(path: str | Path, seed: int, movements_per_class: int,
              force: bool = False, pose_topic: str = POSE_TOPIC, truth: bool = True,
              person: str = "anna", storage: str = "sqlite3") -> Recording:
    """Write a synthetic continuous wrist bag of ``person``; return the stream it holds.

    ``truth`` False and a ``pose_topic`` such as ``/vrpn_mocap/wrist/pose`` give a bag as a user
    records it with ``ros2 bag record``.
    """
    check_topic(pose_topic, truth)
    if movements_per_class < 1:
        raise ValueError(f"movements_per_class must be at least 1, got {movements_per_class}")
    stream = continuous_stream(seed, movements_per_class, person=person)
    write_bag(path, stream, force=force, pose_topic=pose_topic, truth=truth, storage=storage)
    return stream
