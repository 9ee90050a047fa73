"""A rosbag2 bag in MCAP storage, written from serialized (CDR) messages as they arrive.

rosbag2 is C++ and not on PyPI, so :mod:`cvt_sim.ros.rerun_logger` writes the bag itself
with the ``mcap`` library, to rosbag2's conventions (Jazzy, ``rosbag2_storage_mcap``):

* a bag is a directory ``NAME/`` holding ``NAME_0.mcap`` and ``metadata.yaml`` (version 9,
  storage ``mcap``), so ``ros2 bag info NAME`` / ``ros2 bag play NAME`` take it;
* MCAP profile ``ros2``; one schema per message type, named ``pkg/msg/Type``, encoding
  ``ros2msg``, whose text is the ``.msg`` file of the installed interface package followed by
  every type it depends on (``====...`` / ``MSG: pkg/Type`` sections), as rosbag2 builds it;
* one channel per topic, message encoding ``cdr``, channel metadata ``offered_qos_profiles``
  (the publishers' QoS, YAML) and ``topic_type_hash`` (``RIHS01_...``);
* a ``rosbag2`` metadata record with ``ROS_DISTRO``;
* the payloads are the serialized messages exactly as DDS delivered them (``raw=True``
  subscriptions): nothing is re-serialized.

Times: ``log_time`` is the arrival time at the logger (wall clock, ns since the epoch: what
``ros2 bag play`` paces by and Foxglove orders by); ``publish_time`` is the simulated time the
message shows (its header stamp; for unstamped topics the latest ``/clock``, as the ``.rrd``'s
``sim_time``).

Memory stays bounded: messages go into a chunk of at most ``CHUNK_SIZE`` bytes (zstd
compressed when it closes) that is written out as soon as it is full; what stays in memory
for the summary is a few records per chunk and per channel.  A process killed before
:meth:`BagWriter.close` leaves every complete chunk on disk, without summary and without
``metadata.yaml``: ``cvt-sim bag repair NAME`` (:func:`repair_bag`) rewrites what it holds into a
complete bag (``ros2 bag reindex`` or ``mcap recover`` do the same where they are installed).
"""
from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

CHUNK_SIZE = 1 << 20          # bytes of messages per chunk (the mcap library's and rosbag2's default)
ROS_DISTRO = "jazzy"
METADATA_VERSION = 9          # rosbag2 Jazzy's metadata.yaml (offered_qos_profiles as a list)
DELIMITER = "=" * 80 + "\n"
PRIMITIVES = frozenset(("bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
                        "int32", "uint32", "int64", "uint64", "string", "wstring"))
# a field's type at the start of a line ("std_msgs/Header header", "PointField[] fields"), as rosbag2 parses it
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?(?:<=\d+)?\s+")


class BagError(ValueError):
    """The bag cannot be written (reported as one line at start-up)."""


def _share(package: str) -> Path:
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(package))


def _split(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, Type)."""
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise BagError(f"message type {type_name!r}: expected pkg/msg/Type")


def message_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text of ``type_name``: its ``.msg`` and, once each, every type it uses."""
    seen: set[str] = set()

    def text_of(pkg: str, name: str) -> str:
        try:
            return (_share(pkg) / "msg" / f"{name}.msg").read_text()
        except (OSError, LookupError, ValueError) as exc:
            raise BagError(f"no message definition for {pkg}/msg/{name}: {exc}") from None

    def deps(text: str, pkg: str) -> list[str]:
        out = set()
        for m in _FIELD_TYPE.finditer(text):
            t = m.group(1)
            if t in PRIMITIVES:
                continue
            out.add(t if "/" in t else f"{pkg}/{t}")
        return sorted(out)

    def append(pkg: str, name: str) -> str:
        text = text_of(pkg, name)
        out = text
        for dep in deps(text, pkg):
            if dep in seen:
                continue
            seen.add(dep)
            dpkg, dname = _split(dep)
            out += "\n" + DELIMITER + f"MSG: {dep}\n" + append(dpkg, dname)
        return out

    return append(*_split(type_name))


def type_hash(type_name: str) -> str:
    """``RIHS01_...`` of the installed type (the ``.json`` type description beside its ``.msg``), '' if none."""
    pkg, name = _split(type_name)
    try:
        desc = json.loads((_share(pkg) / "msg" / f"{name}.json").read_text())
    except (OSError, LookupError, ValueError):
        return ""
    full = f"{pkg}/msg/{name}"
    for h in desc.get("type_hashes", []):
        if h.get("type_name") == full:
            return h.get("hash_string", "")
    return ""


@dataclass
class _Topic:
    name: str
    type: str
    channel_id: int
    qos: list[dict]
    type_hash: str
    count: int = 0


def qos_dict(profile) -> dict:
    """An rclpy ``QoSProfile`` as rosbag2 Jazzy writes it in metadata.yaml (names lower case)."""
    def t(d) -> dict:
        ns = int(d.nanoseconds)
        return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}
    return {"history": profile.history.name.lower(), "depth": int(profile.depth),
            "reliability": profile.reliability.name.lower(), "durability": profile.durability.name.lower(),
            "deadline": t(profile.deadline), "lifespan": t(profile.lifespan),
            "liveliness": profile.liveliness.name.lower(),
            "liveliness_lease_duration": t(profile.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions)}


def bag_path_for(rrd: Path) -> Path:
    """The bag directory beside a recording: ``DIR/NAME.rrd`` -> ``DIR/NAME/``."""
    return rrd.with_suffix("")


class BagWriter:
    """One rosbag2 bag directory in MCAP storage; :meth:`write` takes serialized messages."""

    def __init__(self, directory: str | os.PathLike, *, chunk_size: int = CHUNK_SIZE, compression: str = "zstd",
                 file_name: str | None = None):
        from mcap.writer import CompressionType, Writer
        from .. import __version__
        self.dir = Path(directory)
        self.file = self.dir / (file_name or f"{self.dir.name}_0.mcap")
        ours = {self.file.name, "metadata.yaml"}
        if self.dir.is_dir():
            # a bag written here before is replaced, as the recording beside it is; anything else is kept
            others = sorted(p.name for p in self.dir.iterdir() if p.name not in ours)
            if others:
                raise BagError(f"bag {self.dir}: the directory exists and holds other files ({', '.join(others[:3])})")
        elif self.dir.exists():
            raise BagError(f"bag {self.dir}: exists and is not a directory")
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            (self.dir / "metadata.yaml").unlink(missing_ok=True)
            self._fh = open(self.file, "wb")
        except OSError as exc:
            raise BagError(f"bag {self.dir}: cannot write: {exc.strerror or exc}") from None
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        self.compression = compression
        self._w = Writer(self._fh, chunk_size=chunk_size, compression=comp)
        self._w.start(profile="ros2", library=f"cvt_sim {__version__} rerun_logger (mcap-python)")
        self._schemas: dict[str, int] = {}
        self.topics: dict[str, _Topic] = {}
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.closed = False

    def add_topic(self, name: str, type_name: str, qos: list[dict] | None = None, *,
                  definition: str | None = None, type_hash_: str | None = None) -> None:
        """Register ``name`` (absolute) with its type (``pkg/msg/Type``) and the publishers' offered QoS
        (``definition`` / ``type_hash_``: given, e.g. from a bag being repaired, instead of looked up)."""
        import yaml
        if name in self.topics:
            return
        sid = self._schemas.get(type_name)
        if sid is None:
            text = definition if definition is not None else message_definition(type_name)
            sid = self._w.register_schema(name=type_name, encoding="ros2msg", data=text.encode())
            self._schemas[type_name] = sid
        qos = list(qos or [])
        h = type_hash_ if type_hash_ is not None else type_hash(type_name)
        meta = {"offered_qos_profiles": yaml.safe_dump(qos, sort_keys=False).strip() if qos else "",
                "topic_type_hash": h}
        cid = self._w.register_channel(topic=name, message_encoding="cdr", schema_id=sid, metadata=meta)
        self.topics[name] = _Topic(name, type_name, cid, qos, h)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        tp = self.topics[topic]
        tp.count += 1
        self._w.add_message(channel_id=tp.channel_id, log_time=log_time_ns, data=data,
                            publish_time=publish_time_ns, sequence=tp.count)
        if self.first_ns is None:
            self.first_ns = log_time_ns
        self.last_ns = log_time_ns if self.last_ns is None else max(self.last_ns, log_time_ns)

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def metadata(self) -> dict:
        start = self.first_ns or 0
        duration = (self.last_ns - start) if self.last_ns is not None else 0
        n = self.message_count
        return {"rosbag2_bagfile_information": {
            "version": METADATA_VERSION, "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration}, "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": n,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.type, "serialization_format": "cdr",
                                    "offered_qos_profiles": t.qos, "type_description_hash": t.type_hash},
                 "message_count": t.count} for t in self.topics.values()],
            "compression_format": "", "compression_mode": "",
            "relative_file_paths": [self.file.name],
            "files": [{"path": self.file.name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": n}],
            "custom_data": None, "ros_distro": ROS_DISTRO}}

    def close(self) -> None:
        """Summary and footer of the MCAP file, then ``metadata.yaml``: the bag is complete."""
        import yaml
        if self.closed:
            return
        self.closed = True
        self._w.add_metadata("rosbag2", {"ROS_DISTRO": ROS_DISTRO})
        self._w.finish()
        self._fh.close()
        tmp = self.dir / "metadata.yaml.tmp"
        tmp.write_text(yaml.safe_dump(self.metadata(), sort_keys=False, default_flow_style=False))
        os.replace(tmp, self.dir / "metadata.yaml")


# ---- repair: a bag whose writer was killed -------------------------------------------------------
@dataclass
class RepairedBag:
    path: Path
    messages: int
    torn: bool              # the file ended inside a record (what a kill leaves); the rest was read
    kept: Path | None       # the original file, kept beside (in-place repair)


def repair_bag(src: str | os.PathLike, dst: str | os.PathLike | None = None) -> RepairedBag:
    """Read every complete record of the bag's MCAP file (a killed writer leaves no summary, a torn last
    chunk and no metadata.yaml) and write them as a complete bag: in place (the original file kept as
    ``NAME_0.mcap.torn``, which rosbag2 ignores) or into ``dst``."""
    import shutil
    import yaml
    from mcap import records as R
    from mcap.stream_reader import StreamReader
    src = Path(src)
    files = sorted(src.glob("*.mcap")) if src.is_dir() else []
    if len(files) != 1:
        raise BagError(f"bag {src}: expected a directory with one .mcap file, found "
                       f"{len(files) if src.is_dir() else 'no directory'}")
    original = files[0]
    out_dir = Path(dst) if dst is not None else src.with_name(f".{src.name}.repair")
    if dst is None and out_dir.exists():
        shutil.rmtree(out_dir)
    w = BagWriter(out_dir, file_name=original.name if dst is None else None)
    schemas: dict[int, object] = {}
    channels: dict[int, object] = {}
    torn = False
    try:
        with open(original, "rb") as f:
            records = iter(StreamReader(f).records)
            while True:
                try:
                    r = next(records)
                except StopIteration:
                    break
                except Exception:                 # the torn end a kill left (EndOfFile, a short chunk, ...)
                    torn = True
                    break
                if isinstance(r, R.Schema):
                    schemas[r.id] = r
                elif isinstance(r, R.Channel):
                    channels[r.id] = r
                elif isinstance(r, R.Message):
                    ch = channels[r.channel_id]
                    if ch.topic not in w.topics:
                        sc = schemas[ch.schema_id]
                        q = ch.metadata.get("offered_qos_profiles") or ""
                        w.add_topic(ch.topic, sc.name, yaml.safe_load(q) if q else [],
                                    definition=sc.data.decode(), type_hash_=ch.metadata.get("topic_type_hash", ""))
                    w.write(ch.topic, r.data, r.log_time, r.publish_time)
    finally:
        w.close()
    if dst is not None:
        return RepairedBag(out_dir, w.message_count, torn, None)
    kept = original.with_name(original.name + ".torn")
    os.replace(original, kept)
    for f in out_dir.iterdir():
        os.replace(f, src / f.name)
    out_dir.rmdir()
    return RepairedBag(src, w.message_count, torn, kept)


def cmd_bag_repair(a) -> int:
    import sys
    try:
        r = repair_bag(a.input, a.output)
    except BagError as exc:
        print(f"cvt-sim: error: {exc}", file=sys.stderr)
        return 2
    state = "ended inside a record (a killed writer); every complete record kept" if r.torn else "read whole"
    kept = f"; original kept as {r.kept}" if r.kept else ""
    print(f"{r.path}: {r.messages} messages, {state}; summary and metadata.yaml written{kept}")
    return 0


def add_parser(sub) -> None:
    """``cvt-sim bag repair`` (registered by cli.build_parser)."""
    b = sub.add_parser("bag", help="rosbag2 bags of rerun_logger: repair one whose writer was killed")
    bs = b.add_subparsers(dest="bag_command", required=True, metavar="BAG_COMMAND")
    p = bs.add_parser("repair", help="rewrite what a bag holds into a complete bag (summary, metadata.yaml)",
                      description="Read every complete record of a bag (MCAP storage) whose writer was killed and "
                                  "write a complete bag: in place, the original file kept as NAME_0.mcap.torn, "
                                  "or into OUTPUT.")
    p.add_argument("input", help="the bag directory")
    p.add_argument("output", nargs="?", help="a new bag directory (default: in place)")
    p.set_defaults(func=cmd_bag_repair)
