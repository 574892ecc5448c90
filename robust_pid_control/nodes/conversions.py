"""Messages <-> arrays for the loop's topics, with the validation the nodes apply, and the QoS
profiles the topics travel with.

Joint names: a ``JointState`` is matched to the model's joint order by name, in any order; an
empty ``name`` list with exactly n values is taken in model order. Unknown, missing or
duplicated names, a wrong number of values and NaN/Inf are ``InvalidMessage`` with the reason.
With ``extra_joints_ignored`` (the controller's /joint_states, as joint_state_broadcaster
publishes them for the whole robot) names beyond the model's are allowed: each array then has
one value per name and only the model's joints' values are read (a NaN elsewhere — what the
broadcaster writes for an interface a joint lacks — is not looked at).

Trajectories are checked like joint_trajectory_controller checks a goal: non-empty, every
model joint named exactly once and no other, each point with n positions, n velocities and n
accelerations (all three: the reference is evaluated by quintic Hermite interpolation), finite
values, strictly increasing ``time_from_start``.
"""

import math
import struct

import numpy as np
from builtin_interfaces.msg import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from robust_pid_control.bag.messages import FixedJointState, header_stamp_ns
from robust_pid_control.core.reference import NS_PER_S, SampledTrajectory

# State, command, clock and internals: reliable and volatile. The writer keeps 10,000 samples
# (5 s at 2 kHz, the recorder's queue) so a recorder that lags behind the lockstep loop loses
# nothing — a reliable KEEP_LAST writer overwrites samples a starved reader has not acknowledged
# yet (measured: 1000 lost 1.0 % of a 60 s recording on the loaded 2-core machine once the raw-CDR
# loop ran faster); readers in the loop need only a few.
LOOP_PUBLISHER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.VOLATILE)
LOOP_SUBSCRIPTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                   reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.VOLATILE)
# /joint_trajectory and the config topic: a late joiner gets the last message.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Their readers keep more than one: with depth 1 a burst from another publisher (e.g. malformed
# trajectories) overwrites a valid one before a busy node has taken it (one history per topic).
LATCHED_SUBSCRIPTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                                      reliability=ReliabilityPolicy.RELIABLE,
                                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class InvalidMessage(ValueError):
    """A message the node ignores; the message says why."""


def stamp_ns(stamp):
    """A builtin_interfaces Time (or Duration) as integer ns."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def set_stamp(stamp, t_ns):
    """Write integer ns ``t_ns`` (>= 0) into a builtin_interfaces Time or Duration."""
    stamp.sec, stamp.nanosec = divmod(t_ns, NS_PER_S)


class JointMatcher:
    """Index map from a message's joint names to model order, cached for the last name list."""

    def __init__(self, joint_names, extra_joints_ignored=False):
        self.joint_names = list(joint_names)
        self.n = len(self.joint_names)
        self.extra_joints_ignored = extra_joints_ignored
        self._index = {name: i for i, name in enumerate(self.joint_names)}
        self._last_names = list(self.joint_names)
        self._last_order = None  # None: already in model order

    def order(self, names):
        """Indices (into the message's arrays) of the model's joints, in model order (None = as given)."""
        if names == self._last_names:
            return self._last_order
        names = list(names)
        if not names:
            return None
        unknown = [name for name in names if name not in self._index]
        if unknown and not self.extra_joints_ignored:
            raise InvalidMessage(f"unknown joint names {unknown}; expected {self.joint_names}")
        missing = [name for name in self.joint_names if name not in names]
        if len(set(names)) != len(names) or missing or (len(names) != self.n and not self.extra_joints_ignored):
            raise InvalidMessage(f"joint names {names} must name each of {self.joint_names} exactly once")
        order = [names.index(name) for name in self.joint_names]
        self._last_names, self._last_order = names, (None if names == self.joint_names else order)
        return self._last_order

    def values(self, names, values, field):
        """``values`` (a message array) as a finite float array in model order."""
        order = self.order(names)
        array = np.array(values, dtype=float)
        expected = len(names) or self.n
        if array.shape != (expected,):
            per = f"one per joint of {self.joint_names}" if expected == self.n else "one per name in the message"
            raise InvalidMessage(f"{field} has {array.size} values; expected {expected} ({per})")
        if order is not None:
            array = array[order]
        if not np.isfinite(array).all():
            raise InvalidMessage(f"{field} contains NaN or Inf: {array.tolist()}")
        return array


_FIELDS = ("position", "velocity", "effort")


class JointStateInput:
    """Raw CDR JointState messages of a loop topic (``raw=True`` subscriptions) -> stamp and
    finite values in model order, with ``JointMatcher``'s rules.

    The loop's own layout (the model's joint names in order, empty frame_id, ``fixed_counts``
    values) is decoded by one ``FixedJointState`` struct call; any other message (names in
    another order or empty, a frame_id, other fields filled — a foreign publisher) goes through
    rclpy's deserializer and ``JointMatcher``, so interoperability never depends on the fast path."""

    def __init__(self, joint_names, fixed_counts, fields, extra_joints_ignored=False):
        self.fixed = FixedJointState(joint_names, fixed_counts)
        self.matcher = JointMatcher(joint_names, extra_joints_ignored)
        self.fields = tuple(fields)
        self._indices = tuple(1 + _FIELDS.index(field) for field in self.fields)

    def read(self, cdr):
        """(stamp_ns, values, problem): ``values`` a tuple of float sequences, one per field in
        model order, or None with ``problem`` saying why the message is invalid (stamp_ns is
        None when not even the header is readable)."""
        decoded = self.fixed.decode(cdr)
        if decoded is not None:
            values = tuple(decoded[i] for i in self._indices)
            for field, array in zip(self.fields, values, strict=True):
                if not all_finite(array):
                    return decoded[0], None, f"{field} contains NaN or Inf: {list(array)}"
            return decoded[0], values, None
        try:
            stamp = header_stamp_ns(cdr)
            msg = deserialize_message(cdr, JointState)
        except (struct.error, RuntimeError):   # too short for a header; rclpy's RMWError
            return None, None, f"not a valid sensor_msgs/JointState ({len(cdr)} bytes)"
        try:
            return stamp, tuple(self.matcher.values(msg.name, getattr(msg, f), f) for f in self.fields), None
        except InvalidMessage as error:
            return stamp, None, str(error)


def joint_state_message(joint_names):
    """A JointState to reuse for publishing, names set, values empty."""
    msg = JointState()
    msg.name = list(joint_names)
    return msg


def trajectory_message(trajectory, joint_names, stamp_ns=0):
    """A ``SampledTrajectory`` as a JointTrajectory anchored at ``stamp_ns`` (header.stamp; 0: sim time 0)."""
    msg = JointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), NS_PER_S)
    msg.joint_names = list(joint_names)
    points = []
    for t_ns, q, qd, qdd in zip(trajectory.times_ns.tolist(), trajectory.positions.tolist(),
                                trajectory.velocities.tolist(), trajectory.accelerations.tolist(),
                                strict=True):
        sec, nanosec = divmod(t_ns, NS_PER_S)
        points.append(JointTrajectoryPoint(positions=q, velocities=qd, accelerations=qdd,
                                           time_from_start=Duration(sec=sec, nanosec=nanosec)))
    msg.points = points
    return msg


def trajectory_from_message(msg, joint_names):
    """(SampledTrajectory in model order, anchor stamp ns) from a JointTrajectory, or
    ``InvalidMessage`` with the joint_trajectory_controller-style reason."""
    names = list(msg.joint_names)
    expected = list(joint_names)
    if not names:
        raise InvalidMessage("trajectory has no joint names")
    unknown = [name for name in names if name not in expected]
    missing = [name for name in expected if name not in names]
    if unknown or missing or len(set(names)) != len(names):
        raise InvalidMessage(f"trajectory joint names {names} do not match {expected} "
                             f"(unknown {unknown}, missing {missing})")
    if not msg.points:
        raise InvalidMessage("trajectory has no points")
    n = len(names)
    columns = [names.index(name) for name in expected]
    arrays = {field: np.empty((len(msg.points), n)) for field in ("positions", "velocities", "accelerations")}
    times = np.empty(len(msg.points), dtype=np.int64)
    for k, point in enumerate(msg.points):
        for field, array in arrays.items():
            values = getattr(point, field)
            if len(values) != n:
                raise InvalidMessage(f"point {k} has {len(values)} {field}; expected {n} "
                                     "(positions, velocities and accelerations are all required)")
            array[k] = values
        times[k] = stamp_ns(point.time_from_start)
    for field, array in arrays.items():
        if not np.isfinite(array).all():
            raise InvalidMessage(f"trajectory {field} contain NaN or Inf")
    if times.size > 1 and not np.all(np.diff(times) > 0):
        raise InvalidMessage("time_from_start must be strictly increasing")
    if times[0] < 0:
        raise InvalidMessage("time_from_start must be >= 0")
    try:
        trajectory = SampledTrajectory(times, *(arrays[f][:, columns] for f in arrays))
    except ValueError as error:
        raise InvalidMessage(str(error)) from None
    return trajectory, stamp_ns(msg.header.stamp)


class ShiftedTrajectory:
    """A SampledTrajectory anchored at ``anchor_ns`` of sim time: sample_ns(t) = inner(t − anchor)."""

    def __init__(self, inner, anchor_ns):
        self.inner, self.anchor_ns = inner, anchor_ns

    def sample_ns(self, t_ns):
        return self.inner.sample_ns(t_ns - self.anchor_ns)

    def sample_floats_ns(self, t_ns):
        return self.inner.sample_floats_ns(t_ns - self.anchor_ns)


def all_finite(values):
    """True when every entry of a short float sequence is finite."""
    return all(math.isfinite(v) for v in values)
