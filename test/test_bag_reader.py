"""bag.reader: the vectorized decoding equals the values written, for every chunk layout it meets."""

import json

import numpy as np
import pytest
from mcap.writer import IndexType, Writer

from robust_pid_control import interface
from robust_pid_control.bag import messages
from robust_pid_control.bag.definitions import message_definition
from robust_pid_control.bag.reader import BagReadError, decode_joint_trajectory, read_bag
from robust_pid_control.bag.writer import BagWriter

JOINTS = ["joint1", "joint2"]
STATES = interface.JOINT_STATES_TOPIC


def _states(count, seed=0):
    rng = np.random.default_rng(seed)
    return [(k * 500_000 + 3 * 10**9, rng.normal(size=2), rng.normal(size=2), rng.normal(size=2))
            for k in range(count)]


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_joint_states_decode_to_the_values_written(tmp_path, compression):
    expected = _states(3000)
    with BagWriter(tmp_path, "bag", compression=compression, chunk_size=4096) as bag:
        bag.add_topic(STATES, interface.TOPIC_TYPES[STATES])
        bag.add_topic(interface.CONFIG_TOPIC, interface.TOPIC_TYPES[interface.CONFIG_TOPIC])
        bag.write(interface.CONFIG_TOPIC, messages.string_cdr(json.dumps({"node": "x"})), 0, 0)
        for t, q, qd, tau in expected:
            bag.write(STATES, messages.joint_state_cdr(t, JOINTS, q, qd, tau), t, t)
    contents = read_bag(tmp_path / "bag")
    assert contents.closed and not contents.warnings
    series = contents.joint_states(STATES)
    assert series.count == 3000 and len(series.groups) == 1
    np.testing.assert_array_equal(series.stamp_ns, [e[0] for e in expected])
    for index, name in enumerate(("position", "velocity", "effort"), start=1):
        np.testing.assert_array_equal(series.field(name, JOINTS), [e[index] for e in expected])
    assert contents.strings(interface.CONFIG_TOPIC) == [(0, json.dumps({"node": "x"}))]


def test_messages_of_different_layouts_are_grouped_by_names(tmp_path):
    """A law switch changes the internals' labels (and length); same-length messages with other
    names fall out of the block decoding and are decoded by their own layout."""
    with BagWriter(tmp_path, "bag", chunk_size=2048) as bag:
        bag.add_topic(STATES, interface.TOPIC_TYPES[STATES])
        for k in range(400):
            names = (["a", "b"] if k % 3 else ["c", "d"]) if k < 300 else ["a", "b", "e"]
            bag.write(STATES, messages.joint_state_cdr(k, names, [k, -k, 2 * k][:len(names)],
                                                       frame_id="law1" if k < 300 else "law22"), k, k)
    series = read_bag(tmp_path / "bag").joint_states(STATES)
    columns = series.columns()
    k = np.arange(400)
    np.testing.assert_array_equal(columns["a"], np.where((k % 3 != 0) | (k >= 300), k, np.nan))
    np.testing.assert_array_equal(columns["c"], np.where((k % 3 == 0) & (k < 300), k, np.nan))
    np.testing.assert_array_equal(columns["e"], np.where(k >= 300, 2 * k, np.nan))
    assert series.frame_ids()[299] == "law1" and series.frame_ids()[300] == "law22"


def test_chunks_without_message_indexes_are_walked(tmp_path):
    path = tmp_path / "plain.mcap"
    expected = _states(500)
    with path.open("wb") as stream:
        writer = Writer(stream, chunk_size=2048, index_types=IndexType.NONE)
        writer.start("ros2", "test")
        schema = writer.register_schema(interface.TOPIC_TYPES[STATES], "ros2msg",
                                        message_definition(interface.TOPIC_TYPES[STATES]).encode())
        channel = writer.register_channel(STATES, "cdr", schema)
        for t, q, qd, tau in expected:
            writer.add_message(channel, t, messages.joint_state_cdr(t, JOINTS, q, qd, tau), t)
        writer.finish()
    series = read_bag(path).joint_states(STATES)
    np.testing.assert_array_equal(series.field("position", JOINTS), [e[1] for e in expected])


def test_an_unclosed_bag_is_read_up_to_its_last_complete_chunk(tmp_path):
    with BagWriter(tmp_path, "bag", chunk_size=4096) as bag:
        bag.add_topic(STATES, interface.TOPIC_TYPES[STATES])
        for t, q, qd, tau in _states(3000):
            bag.write(STATES, messages.joint_state_cdr(t, JOINTS, q, qd, tau), t, t)
    mcap = tmp_path / "bag" / "bag_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 6 // 10])
    contents = read_bag(tmp_path / "bag")
    assert not contents.closed
    assert 0 < contents.count(STATES) < 3000
    assert "bag was not closed properly" in contents.warnings[0]
    assert f"analyzing {contents.count(STATES)} messages" in contents.warnings[0]


@pytest.mark.parametrize("content, problem", [(b"", "is empty"), (b"garbage" * 10, "not an MCAP file")])
def test_a_file_that_is_not_mcap_is_rejected(tmp_path, content, problem):
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    with pytest.raises(BagReadError, match=problem):
        read_bag(path)


def test_a_directory_without_bag_files_is_rejected(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(BagReadError, match="is not a bag"):
        read_bag(tmp_path)


def test_trajectory_points_decode_exactly():
    rng = np.random.default_rng(1)
    for count in (0, 1, 7, 1001):
        times = np.cumsum(rng.integers(1, 10**9, count))
        arrays = [rng.normal(size=(count, 2)) for _ in range(3)]
        stamp, names, decoded_times, *decoded = decode_joint_trajectory(
            messages.joint_trajectory_cdr(5, JOINTS, times.tolist(), *arrays))
        assert (stamp, names) == (5, JOINTS)
        np.testing.assert_array_equal(decoded_times, times)
        for got, want in zip(decoded, arrays, strict=True):
            np.testing.assert_array_equal(got, want.reshape(count, 2))
