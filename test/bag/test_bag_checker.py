"""check_rosbag2_compat against a good file and one file per broken rule (built with mcap's raw Writer)."""
from __future__ import annotations

import os
import sys

import pytest
from mcap.writer import CompressionType, Writer

sys.path.insert(0, os.path.dirname(__file__))
from bag_helpers import sample_bag  # noqa: E402

from followme_msgs_py.bag import check_rosbag2_compat, message_definition, type_hash
from followme_msgs_py.bag.cdr import encode_float64
from followme_msgs_py.bag.checker import main as checker_main
from followme_msgs_py.bag.qos_yaml import default_qos_yaml

GOOD = dict(profile="ros2", schema_encoding="ros2msg", schema_text=None, msg_encoding="cdr",
            qos=default_qos_yaml(), type_hash=type_hash("std_msgs/msg/Header"), statistics=True,
            rosbag2=True, compression=CompressionType.ZSTD)


def make(path, **over):
    o = dict(GOOD, **over)
    text = message_definition("std_msgs/msg/Header") if o["schema_text"] is None else o["schema_text"]
    with open(path, "wb") as f:
        w = Writer(f, compression=o["compression"], use_statistics=o["statistics"])
        w.start(profile=o["profile"], library="test")
        sid = w.register_schema("std_msgs/msg/Header", o["schema_encoding"], text.encode())
        meta = {}
        if o["qos"] is not None:
            meta["offered_qos_profiles"] = o["qos"]
        if o["type_hash"] is not None:
            meta["topic_type_hash"] = o["type_hash"]
        cid = w.register_channel("/h", o["msg_encoding"], sid, meta)
        for i in range(5):
            w.add_message(cid, log_time=i, publish_time=i, data=encode_float64(1.0))
        if o["rosbag2"]:
            w.add_metadata("rosbag2", {"serialized_metadata": "version: 9\ntopics_with_message_count: []\n"})
        w.finish()
    return path


def test_good_raw_file_and_bagwriter_file_pass(tmp_path):
    assert check_rosbag2_compat(make(tmp_path / "good.mcap")) == []
    assert check_rosbag2_compat(sample_bag(tmp_path / "bw.mcap", n=5)) == []


@pytest.mark.parametrize("override, expected", [
    ({"profile": ""}, "header profile is ''"),
    ({"schema_encoding": "ros2idl"}, "encoding 'ros2idl', not 'ros2msg'"),
    ({"schema_text": message_definition("std_msgs/msg/Header").split("\n" + "=" * 80)[0]},
     "lacks dependency definition(s) ['builtin_interfaces/Time']"),
    ({"schema_text": ""}, "empty message definition"),
    ({"msg_encoding": "json"}, "message encoding 'json', not 'cdr'"),
    ({"qos": None}, "no offered_qos_profiles"),
    ({"qos": "history: keep_last\ndepth: 1"}, "must be a YAML list"),
    ({"qos": "- [unclosed"}, "not YAML"),
    ({"type_hash": None}, "no topic_type_hash"),
    ({"type_hash": "md5:abc"}, "is not an RIHS01 hash"),
    ({"statistics": False}, "no Statistics record"),
    ({"rosbag2": False}, "no 'rosbag2' metadata record"),
    ({"compression": CompressionType.LZ4}, "compression 'lz4', not 'zstd'"),
    ({"compression": CompressionType.NONE}, "compression 'none', not 'zstd'"),
])
def test_each_rule_is_detected(tmp_path, override, expected):
    problems = check_rosbag2_compat(make(tmp_path / "bad.mcap", **override))
    assert len(problems) == 1, problems
    assert expected in problems[0]


def test_truncated_and_not_mcap(tmp_path):
    p = sample_bag(tmp_path / "t.mcap", n=200)
    data = p.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) - 100])
    probs = check_rosbag2_compat(tmp_path / "cut.mcap")
    assert any("truncated" in x for x in probs)
    (tmp_path / "txt.mcap").write_bytes(b"0,1,2\n" * 10)
    assert check_rosbag2_compat(tmp_path / "txt.mcap") == ["not an mcap file (bad magic)"]


def test_cli_exit_codes(tmp_path, capsys):
    good = make(tmp_path / "good.mcap")
    bad = make(tmp_path / "bad.mcap", msg_encoding="json")
    assert checker_main([str(good)]) == 0
    assert checker_main([str(bad)]) == 1
    assert checker_main([str(tmp_path / "none.mcap")]) == 2
    err = capsys.readouterr().err
    assert "no such file" in err and "Traceback" not in err
