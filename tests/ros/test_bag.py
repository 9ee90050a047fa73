"""The rosbag2 bag writer on its own: bounded memory over a 60 s run, schemas, metadata, replacing a bag.

(The bag written over real DDS and read back with ``rosbags`` is in test_rerun_logger.py.)
"""
from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

pytest.importorskip("rclpy")

from cvt_sim.ros.runtime import quiet_rosidl_import  # noqa: E402

quiet_rosidl_import()

from cvt_msgs_py import convert as C  # noqa: E402
from cvt_msgs_py import topics as T  # noqa: E402

from cvt_sim.ros import bag as B  # noqa: E402

pytestmark = pytest.mark.ros

RUN_S = 60.0
# sim_node's default publish rates [Hz sim time] (configs/ros/default.yaml: the contract's revision lowers
# ratio to 100 Hz and chain/* to 50 Hz; the higher ones are the harder case) and the controller's at 1 kHz
RATES = {T.STATUS: 1000, T.PULLEY_JOINT_STATES: 1000, T.CLOCK: 1000, T.TCU_STATUS: 1000, T.RATIO: 1000,
         T.CHAIN_ELEMENTS: 200, T.CHAIN_POSES: 200}
# what the writer may hold at once: the open chunk (CHUNK_SIZE of messages), its compressed copy while it is
# written, the per-chunk message indexes; the summary adds ~100 bytes per chunk (~150 chunks in 60 s)
MEMORY_BOUND_B = 4 * B.CHUNK_SIZE
# what may grow: the summary's records of each chunk written (chunk index, its per-channel message-index
# offsets, ~1.2 kB measured); everything else is freed when a chunk is written out
SUMMARY_PER_CHUNK_B = 2048


def _payloads() -> dict[str, tuple[str, bytes]]:
    from rclpy.serialization import serialize_message
    el = C.ChainElements.empty(75, 0.0)
    msgs = {T.STATUS: C.status_to_msg(C.Record(0.0, {f: 1.0 for f in C.STATUS_FIELDS})),
            T.PULLEY_JOINT_STATES: C.joint_states_to_msg(C.PulleyStates(0.0, np.ones(2), np.ones(2), np.ones(2))),
            T.CLOCK: C.clock_msg(0.0),
            T.TCU_STATUS: C.tcu_status_to_msg(C.Record(0.0, {f: 1.0 for f in C.TCU_STATUS_FIELDS})),
            T.RATIO: C.float64_msg(1.0), T.CHAIN_ELEMENTS: C.elements_to_msg(el),
            T.CHAIN_POSES: C.poses_to_msg(np.zeros((75, 3)), 0.0)}
    out = {}
    for k, m in msgs.items():
        cls = type(m)
        out[k] = (f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}", serialize_message(m))
    return out


def test_memory_stays_bounded_over_a_60_s_run(tmp_path):
    """60 s of simulated time at the default rates (5,400 messages, ~5 MB a second): the writer's Python
    memory peaks under MEMORY_BOUND_B and does not grow with the run."""
    payloads = _payloads()
    w = B.BagWriter(tmp_path / "long")
    for k, (typ, _) in payloads.items():
        w.add_topic(f"/cvt/{k}", typ, [])
    period_ns = 1_000_000
    every = {k: 1000 // hz for k, hz in RATES.items()}
    rate_bytes = sum(len(payloads[k][1]) * hz for k, hz in RATES.items())
    print(f"bag writer: {sum(RATES.values())} messages, {rate_bytes / 1e6:.2f} MB per simulated second")
    tracemalloc.start()
    try:
        held = []                                              # (sim s, memory held) every 0.1 s
        for i in range(int(RUN_S * 1000)):
            t = i * period_ns
            for k, n in every.items():
                if i % n == 0:
                    w.write(f"/cvt/{k}", payloads[k][1], 1_700_000_000_000_000_000 + t, t)
            if i % 100 == 0:
                held.append((i * 1e-3, tracemalloc.get_traced_memory()[0]))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    w.close()
    total = rate_bytes * RUN_S
    assert total > 100 * B.CHUNK_SIZE, total                  # the run is far larger than the bound
    assert peak < MEMORY_BOUND_B, f"peak {peak / 1e6:.1f} MB for {total / 1e6:.0f} MB of messages"
    # the open chunk fills and empties every ~0.4 s: compare the highs of 10 s windows, early and late
    early = max(m for ts, m in held if 10 <= ts < 20)
    late = max(m for ts, m in held if 50 <= ts < 60)
    chunks_between = 40.0 * rate_bytes / B.CHUNK_SIZE + 1       # from the 10-20 s highs to the 50-60 s ones
    assert late - early < chunks_between * SUMMARY_PER_CHUNK_B, (early, late, chunks_between)
    assert w.message_count == sum(int(RUN_S * hz) for hz in RATES.values())
    size = w.file.stat().st_size
    print(f"bag writer, {RUN_S:g} s: {total / 1e6:.0f} MB of messages -> {size / 1e6:.1f} MB file; Python memory "
          f"peak {peak / 1e6:.2f} MB, highs {early / 1e6:.2f} MB (10-20 s) and {late / 1e6:.2f} MB (50-60 s)")
    assert size < total                                        # chunks compressed (zstd)


def test_schema_text_is_rosbag2s_concatenation_of_the_installed_definitions():
    text = B.message_definition("sensor_msgs/msg/PointCloud2")
    sections = [ln for ln in text.splitlines() if ln.startswith("MSG: ")]
    assert sections == ["MSG: sensor_msgs/PointField", "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert text.count(B.DELIMITER) == 3
    head = text.split(B.DELIMITER)[0]
    assert "PointField[] fields" in head and "uint8[] data" in head
    assert B.type_hash("sensor_msgs/msg/PointCloud2").startswith("RIHS01_")
    with pytest.raises(B.BagError, match="no message definition"):
        B.message_definition("sensor_msgs/msg/NoSuchType")


def test_a_bag_is_replaced_but_a_foreign_directory_refused(tmp_path):
    w = B.BagWriter(tmp_path / "run")
    w.add_topic("/cvt/ratio", "std_msgs/msg/Float64", [])
    w.write("/cvt/ratio", b"\0\1\0\0" + bytes(8), 1, 1)
    w.close()
    meta = (tmp_path / "run" / "metadata.yaml").read_text()
    assert "version: 9" in meta and "storage_identifier: mcap" in meta and "ros_distro: jazzy" in meta
    B.BagWriter(tmp_path / "run").close()                    # again: replaced
    (tmp_path / "run" / "notes.txt").write_text("mine")
    with pytest.raises(B.BagError, match="holds other files"):
        B.BagWriter(tmp_path / "run")


def test_repair_of_a_killed_writers_bag(tmp_path):
    """A bag cut inside a chunk (what kill -9 leaves: no summary, no metadata.yaml): ``cvt-sim bag repair``
    keeps every complete chunk, and rosbags reads the result with its schemas, QoS and type hash."""
    import subprocess
    import sys
    from pathlib import Path
    from rosbags.rosbag2 import Reader
    src = B.BagWriter(tmp_path / "run", chunk_size=4096)
    qos = [B.qos_dict(T.OUTPUT_QOS)]
    src.add_topic("/cvt/ratio", "std_msgs/msg/Float64", qos)
    payloads = [b"\0\1\0\0" + np.float64(i).tobytes() for i in range(3000)]
    for i, d in enumerate(payloads):
        src.write("/cvt/ratio", d, 1_700_000_000_000_000_000 + i * 1000, i * 1_000_000)
    src._fh.close()                                         # killed: no finish(), no summary
    whole = src.file.read_bytes()
    src.file.write_bytes(whole[: len(whole) * 2 // 3])      # killed: a torn chunk, no summary
    assert not (tmp_path / "run" / "metadata.yaml").exists()
    cli = Path(sys.executable).with_name("cvt-sim")
    p = subprocess.run([str(cli), "bag", "repair", str(tmp_path / "run")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "killed writer" in p.stdout and (tmp_path / "run" / "run_0.mcap.torn").exists()
    with Reader(tmp_path / "run") as reader:
        (c,) = reader.connections
        assert c.msgtype == "std_msgs/msg/Float64" and c.digest.startswith("RIHS01_")
        assert c.ext.offered_qos_profiles[0].depth == T.OUTPUT_QOS.depth
        got = [(t, bytes(raw)) for _, t, raw in reader.messages()]
    n = len(got)
    assert 1000 < n < 3000                                  # the complete chunks, not the torn one
    assert got == [(1_700_000_000_000_000_000 + i * 1000, payloads[i]) for i in range(n)]
    bad = subprocess.run([str(cli), "bag", "repair", str(tmp_path / "nothing")], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and bad.stderr.startswith("cvt-sim: error: bag") and "Traceback" not in bad.stderr


def test_rerun_reads_the_bag(tmp_path):
    """Rerun's own MCAP support (``rerun mcap check`` / ``convert``, its ROS 2 decoders) takes the bag: a third
    implementation of the format, the schemas and CDR, beside mcap and rosbags."""
    import subprocess
    import sys
    from pathlib import Path
    from rerun.chunk import RrdReader
    w = B.BagWriter(tmp_path / "b")
    names = {}
    for k, (typ, data) in _payloads().items():
        names[k] = k if k.startswith("/") else f"/cvt/{k}"
        w.add_topic(names[k], typ, [B.qos_dict(T.OUTPUT_QOS)])
        for i in range(5):
            w.write(names[k], data, 1_700_000_000_000_000_000 + i * 10**6, i * 10**6)
    w.close()
    rr = Path(sys.executable).with_name("rerun")
    env = {"XDG_CONFIG_HOME": str(tmp_path / "xdg"), "PATH": "/usr/bin:/bin"}
    subprocess.run([str(rr), "analytics", "disable"], env=env, capture_output=True, timeout=60)
    chk = subprocess.run([str(rr), "mcap", "check", str(w.file)], env=env, capture_output=True, text=True, timeout=120)
    assert chk.returncode == 0, chk.stdout + chk.stderr
    for name in names.values():
        assert any(ln.split()[:1] == ["ok"] and name in ln for ln in chk.stdout.splitlines()), (name, chk.stdout)
    out = tmp_path / "b.rrd"
    cv = subprocess.run([str(rr), "mcap", "convert", str(w.file), "-o", str(out)], env=env, capture_output=True,
                        text=True, timeout=120)
    assert cv.returncode == 0, cv.stderr
    rows: dict[str, int] = {}
    for ch in RrdReader(str(out)).stream().to_chunks():
        if not ch.is_static:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    # decoded, not only carried: JointState into its position / velocity / effort series
    for leaf in ("position", "velocity", "effort"):
        assert rows.get(f"/cvt/pulleys/joint_states/{leaf}") == 5, rows
    assert all(rows.get(n, 0) >= 5 for n in names.values()), rows
