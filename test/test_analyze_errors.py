"""analyze on bad input: one line naming the problem, a non-zero exit, never a traceback."""

import subprocess
import sys

import pytest
from test_analyze import write_synthetic_bag

from robust_pid_control import interface
from robust_pid_control.bag import messages
from robust_pid_control.bag.writer import BagWriter
from robust_pid_control.cli.analyze import NAME, analyze
from robust_pid_control.cli.common import run_cli


def _analyze(capsys, *argv):
    status = run_cli(NAME, analyze, list(argv))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def _only_topic_bag(directory):
    with BagWriter(directory, "clock_only") as bag:
        bag.add_topic(interface.CLOCK_TOPIC, interface.TOPIC_TYPES[interface.CLOCK_TOPIC])
        bag.write(interface.CLOCK_TOPIC, messages.clock_cdr(0), 0, 0)
    return bag.path


def _bad_inputs(tmp_path):
    (tmp_path / "empty_dir").mkdir()
    (tmp_path / "garbage.mcap").write_bytes(b"\x00garbage" * 100)
    (tmp_path / "empty.mcap").write_bytes(b"")
    return {
        "missing": (tmp_path / "does_not_exist", "no such file or directory"),
        "not a bag": (tmp_path / "empty_dir", "is not a bag"),
        "corrupt": (tmp_path / "garbage.mcap", "not an MCAP file"),
        "empty": (tmp_path / "empty.mcap", "is empty"),
        "missing topics": (_only_topic_bag(tmp_path), "no /joint_states messages"),
        "unexpected type": (write_synthetic_bag(tmp_path, "wrong_type", states_type="std_msgs/msg/String"),
                            "has type std_msgs/msg/String; expected sensor_msgs/msg/JointState"),
        "no reference": (write_synthetic_bag(tmp_path, "no_reference", reference=False), "no reference"),
    }


def test_each_bad_input_gives_one_line_and_a_non_zero_exit(tmp_path, capsys):
    for case, (path, message) in _bad_inputs(tmp_path).items():
        status, out, err = _analyze(capsys, str(path))
        assert status != 0, case
        assert err.count("\n") == 1 and message in err and err.startswith("analyze: error: "), (case, err)
        assert out == ""


def test_bad_inputs_never_print_a_traceback_from_the_command(tmp_path):
    paths = [str(path) for path, _ in _bad_inputs(tmp_path).values()]
    for path in paths[:3] + paths[-1:]:
        result = subprocess.run([sys.executable, "-m", "robust_pid_control.cli.analyze", path],
                                capture_output=True, text=True, check=False, timeout=60)
        assert result.returncode != 0 and "Traceback" not in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1


def test_a_truncated_bag_is_analyzed_with_a_warning(tmp_path, capsys):
    path = write_synthetic_bag(tmp_path, "cut")
    mcap = path / "cut_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    status, out, err = _analyze(capsys, str(path))
    assert status == 0
    assert "bag was not closed properly" in err and "up to the last complete chunk" in err
    assert "RMS e" in out


def test_a_bag_without_config_is_analyzed_with_a_warning(tmp_path, capsys):
    status, out, err = _analyze(capsys, str(write_synthetic_bag(tmp_path, "no_config", config=False)))
    assert status == 0 and "no /robust_pid_control/config" in err and "true unknown" not in out


@pytest.mark.parametrize("value", ["-1", "nan"])
def test_a_negative_transient_is_rejected(tmp_path, capsys, value):
    status, _, err = _analyze(capsys, str(tmp_path), "--transient", value)
    assert status != 0 and "--transient" in err
