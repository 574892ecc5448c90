"""The loop's raw-CDR hot path: ``FixedJointState`` (one struct call per message) writes the bags'
bytes, which rclpy and rosbags read as ordinary JointStates, and ``JointStateInput`` applies the
nodes' validation rules on the fast path and on the general-parser fallback alike."""

import math

import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from robust_pid_control.bag import messages
from robust_pid_control.nodes.conversions import JointStateInput

JOINTS = ("joint1", "joint2")
LAYOUTS = [  # (names, counts, frame_id): the loop's three layouts and some odd ones
    (JOINTS, (2, 2, 2), ""),
    (JOINTS, (0, 0, 2), ""),
    (("e/joint1", "e/joint2", "p_hat/p1", "lyapunov", "b"), (5, 0, 0), "robust_adaptive_pid_known"),
    (("abc",), (1, 0, 3), "q"),
    ((), (0, 0, 0), "x"),
]


def values_for(counts):
    return [[0.25 * k - 1.5 + 10 * field for k in range(count)] for field, count in enumerate(counts)]


@pytest.mark.parametrize(("names", "counts", "frame_id"), LAYOUTS)
def test_fixed_layout_bytes_are_the_bags_bytes_and_an_ordinary_joint_state(names, counts, frame_id):
    codec = messages.FixedJointState(names, counts, frame_id)
    position, velocity, effort = values_for(counts)
    stamp = 1_234_567_890_123
    cdr = codec.encode(stamp, position, velocity, effort)
    assert cdr == messages.joint_state_cdr(stamp, names, position, velocity, effort, frame_id)
    assert len(cdr) == codec.size
    msg = deserialize_message(cdr, JointState)        # rclpy's own type support reads it
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1234, 567_890_123)
    assert (msg.header.frame_id, list(msg.name)) == (frame_id, list(names))
    assert [list(msg.position), list(msg.velocity), list(msg.effort)] == [position, velocity, effort]
    assert codec.decode(cdr) == (stamp, tuple(position), tuple(velocity), tuple(effort))


def test_decode_declines_every_other_layout():
    codec = messages.FixedJointState(JOINTS, (2, 2, 2))
    same_length = messages.joint_state_cdr(0, JOINTS, [1.0, 2.0, 3.0], [4.0], [5.0, 6.0])
    assert len(same_length) == codec.size          # equal size, other counts
    others = [
        same_length,
        messages.joint_state_cdr(0, ("joint2", "joint1"), [1.0, 2.0], [1.0, 2.0], [1.0, 2.0]),
        messages.joint_state_cdr(0, ("joint1", "joint3"), [1.0, 2.0], [1.0, 2.0], [1.0, 2.0]),
        messages.joint_state_cdr(0, JOINTS, [1.0, 2.0], [1.0, 2.0], [1.0, 2.0], frame_id="w"),
        messages.joint_state_cdr(0, JOINTS, [1.0, 2.0], [1.0, 2.0], []),
        b"\x01\x00\x00\x00" + codec.encode(0, (1.0, 2.0), (1.0, 2.0), (1.0, 2.0))[4:],   # big endian
        b"",
    ]
    assert [codec.decode(cdr) for cdr in others] == [None] * len(others)
    with pytest.raises(ValueError, match="3 values where the layout has 2"):
        codec.encode(0, (1.0, 2.0, 3.0), (1.0, 2.0), (1.0, 2.0))


def test_input_rules_hold_on_the_fast_path_and_the_fallback():
    states = JointStateInput(JOINTS, (2, 2, 2), ("position", "velocity"))
    fast = messages.joint_state_cdr(5, JOINTS, [0.1, 0.2], [0.3, 0.4], [0.0, 0.0])
    assert states.fixed.decode(fast) is not None
    assert states.read(fast) == (5, ((0.1, 0.2), (0.3, 0.4)), None)
    # Names in another order or none at all (model order), a frame_id, no effort: the general parser.
    for names, q, qd, frame_id in ((("joint2", "joint1"), [0.2, 0.1], [0.4, 0.3], ""),
                                   ((), [0.1, 0.2], [0.3, 0.4], ""),
                                   (JOINTS, [0.1, 0.2], [0.3, 0.4], "base")):
        cdr = messages.joint_state_cdr(6, names, q, qd, (), frame_id)
        assert states.fixed.decode(cdr) is None
        stamp, values, problem = states.read(cdr)
        assert (stamp, problem) == (6, None)
        assert [list(v) for v in values] == [[0.1, 0.2], [0.3, 0.4]]
    bad = {
        messages.joint_state_cdr(7, JOINTS, [math.nan, 0.2], [0.3, 0.4], [0.0, 0.0]): "position contains NaN",
        messages.joint_state_cdr(7, JOINTS, [0.1, 0.2], [0.3, -math.inf], [0.0, 0.0]): "velocity contains NaN or Inf",
        messages.joint_state_cdr(7, JOINTS, [math.inf, 0.2], [0.3, 0.4], [], "w"): "position contains NaN or Inf",
        messages.joint_state_cdr(7, ("joint1", "elbow"), [0.1, 0.2], [0.3, 0.4], [0.0, 0.0]): "unknown joint",
        messages.joint_state_cdr(7, JOINTS, [0.1], [0.3, 0.4], [0.0, 0.0]): "position has 1 values; expected 2",
    }
    for cdr, reason in bad.items():
        stamp, values, problem = states.read(cdr)
        assert (stamp, values) == (7, None) and reason in problem
    assert states.read(b"\x00\x01\x00\x00\x07") == (None, None, "not a valid sensor_msgs/JointState (5 bytes)")
    stamp, values, problem = states.read(messages.joint_state_cdr(8, JOINTS, [0.1, 0.2], [0.3, 0.4])[:-9])
    assert values is None and "not a valid sensor_msgs/JointState" in problem
