"""MCAP chunk compression: zstd by default for BagWriter, ``simulate --output`` and the recorder
(tested in test_recorder.py), none on request; every reader reads both; metadata.yaml states the
compression as rosbag2 does for storage-plugin (chunk) compression; a missing compression package
is one line naming it and how to install it."""

import subprocess
import sys

import pytest
import yaml
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader
from test_bag_writer import write_loop_bag

from robust_pid_control import interface
from robust_pid_control.bag import writer
from robust_pid_control.bag.reader import BagReadError, read_bag
from robust_pid_control.bag.writer import BagWriter, compression_problem
from robust_pid_control.nodes.recorder import validate_config
from robust_pid_control.nodes.runtime import ParameterError


def chunk_compressions(mcap_path):
    """The compression field of every chunk of an MCAP file, in file order."""
    with open(mcap_path, "rb") as stream:
        return [record.compression for record in StreamReader(stream, emit_chunks=True).records
                if isinstance(record, Chunk)]


def rosbag2_compression_fields(bag_dir):
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return info["compression_format"], info["compression_mode"]


def test_bag_writer_compresses_chunks_with_zstd_by_default(tmp_path):
    with BagWriter(tmp_path, "bag", chunk_size=2048) as bag:
        bag.add_topic(interface.CLOCK_TOPIC, interface.TOPIC_TYPES[interface.CLOCK_TOPIC])
        for k in range(500):
            bag.write(interface.CLOCK_TOPIC, b"\x00\x01\x00\x00" + k.to_bytes(8, "little"), k, k)
    compressions = chunk_compressions(tmp_path / "bag" / "bag_0.mcap")
    assert len(compressions) > 1 and set(compressions) == {"zstd"}
    # Chunk compression is the storage plugin's: rosbag2 leaves its own compression fields empty.
    assert rosbag2_compression_fields(tmp_path / "bag") == ("", "")


@pytest.mark.parametrize("compression, chunk", [("none", ""), ("zstd", "zstd"), ("lz4", "lz4")])
def test_chunks_carry_the_compression_asked_for_and_metadata_yaml_names_none(tmp_path, compression, chunk):
    write_loop_bag(tmp_path, compression, steps=300)
    assert set(chunk_compressions(tmp_path / "loop" / "loop_0.mcap")) == {chunk}
    assert rosbag2_compression_fields(tmp_path / "loop") == ("", "")


def simulate_bag(directory, *args):
    result = subprocess.run([sys.executable, "-m", "robust_pid_control.cli.simulate", "--law", "pd_gravity",
                             "--duration", "1", "--output", str(directory), *args],
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stderr
    return directory / "pd_gravity"


def test_simulate_output_is_zstd_by_default_and_none_on_request_with_the_same_messages(tmp_path):
    compressed = simulate_bag(tmp_path / "zstd")
    plain = simulate_bag(tmp_path / "none", "--compression", "none")
    assert set(chunk_compressions(compressed / "pd_gravity_0.mcap")) == {"zstd"}
    assert set(chunk_compressions(plain / "pd_gravity_0.mcap")) == {""}
    size = {bag: (bag / "pd_gravity_0.mcap").stat().st_size for bag in (compressed, plain)}
    assert size[compressed] < size[plain] / 2, size   # 2000 steps of smooth floats compress well

    def with_rosbags(bag):
        with AnyReader([bag]) as reader:
            return [(connection.topic, timestamp, bytes(raw)) for connection, timestamp, raw in reader.messages()]

    assert with_rosbags(compressed) == with_rosbags(plain)
    # This package's own reader (analyze's) decompresses the chunks itself.
    states = [list(read_bag(bag, topics=[interface.JOINT_STATES_TOPIC]).messages[interface.JOINT_STATES_TOPIC]
                   .payloads()) for bag in (compressed, plain)]
    assert len(states[0]) == 2001 and states[0] == states[1]     # t = 0 .. 0.9995 s, then the final state


@pytest.mark.parametrize("compression, package", [("zstd", "zstandard"), ("lz4", "lz4")])
def test_a_missing_compression_package_is_one_line_naming_it_and_how_to_install_it(
        tmp_path, monkeypatch, compression, package):
    monkeypatch.setitem(sys.modules, writer.COMPRESSION_PACKAGES[compression][0], None)   # import fails
    problem = compression_problem(compression)
    assert f"needs the Python package {package}" in problem and f"pip install {package}" in problem
    assert "choose none" in problem
    with pytest.raises(ValueError, match=f"compression '{compression}': needs the Python package {package}"):
        BagWriter(tmp_path, "bag", compression=compression)
    assert not (tmp_path / "bag").exists()
    values = {"topics": ["/joint_states"], "output_directory": str(tmp_path), "bag_name": "bag",
              "chunk_size": 4096, "compression": compression, "overwrite": False, "queue_depth": 10,
              "log_time": "receive"}
    with pytest.raises(ParameterError, match=f"compression='{compression}': needs the Python package {package}"):
        validate_config(values)
    assert compression_problem("none") == ""
    assert validate_config({**values, "compression": "none"}).compression == "none"


def test_unknown_compression_names_the_valid_ones():
    assert compression_problem("brotli") == "must be one of zstd, lz4, none"


def test_reading_zstd_chunks_without_zstandard_names_the_package_not_a_broken_bag(tmp_path, monkeypatch):
    write_loop_bag(tmp_path, "zstd", steps=50)
    monkeypatch.setitem(sys.modules, "zstandard", None)
    with pytest.raises(BagReadError, match="has zstd chunks, which need the Python package zstandard") as error:
        read_bag(tmp_path / "loop")
    assert "pip install zstandard" in str(error.value) and "not closed" not in str(error.value)
