"""An offline run (``SimulationLog``) as a rosbag2 MCAP bag with the topics of a ROS run.

Per control period k (stamp t_k = k·T, log time = publish time = t_k), in this order:
``/clock`` (t_k), ``/joint_states`` (position q_k, velocity q̇_k, effort = the torque applied over
[t_{k−1}, t_k], zero for k = 0 — arm_sim's rule), ``/joint_command`` (effort τ_k, the torque
applied over [t_k, t_{k+1}]) and ``/controller/internals`` (name = the law's labels, position =
its snapshot, frame_id = the law). Then, as arm_sim does when its duration is reached, the final
state at t_N (/clock and /joint_states only: no command answers it).
Before them, at stamp 0: one ``/robust_pid_control/config`` JSON per node
(``{"node", "stamp_ns", "parameters"}``, as the nodes publish it) and the reference on
``/joint_trajectory`` (header stamp 0). The configs also go into the MCAP metadata record
``robust_pid_control`` ({node: JSON}), as the recorder writes it.

So ``analyze --json`` on the bag reproduces ``simulate --json`` of the same run exactly.
"""

import json

from robust_pid_control import interface
from robust_pid_control.bag import messages
from robust_pid_control.bag.writer import DEFAULT_COMPRESSION, BagError, BagWriter, offered_qos
from robust_pid_control.core import config

CONFIG_METADATA_NAME = "robust_pid_control"
LOOP_DEPTH = 10000  # the nodes' loop publishers (nodes/conversions.py LOOP_PUBLISHER_QOS)


class BagExportError(ValueError):
    """The bag cannot be written (exists, unwritable directory, ...); the message names the path."""


def config_documents(parameters, stamp_ns=0):
    """{node: JSON text} of each node's parameters, in the config topic's format."""
    return {node: json.dumps({"node": node, "stamp_ns": int(stamp_ns), "parameters": dict(sorted(values.items()))})
            for node, values in parameters.items()}


def _add_topics(bag):
    for topic, type_name in interface.TOPIC_TYPES.items():
        latched = topic in interface.LATCHED_TOPICS
        bag.add_topic(topic, type_name, [offered_qos(durability="transient_local" if latched else "volatile",
                                                     depth=1 if latched else LOOP_DEPTH)])


def write_simulation_bag(log, parameters, directory, name=None, overwrite=False, compression=DEFAULT_COMPRESSION):
    """Write ``log`` (run with ``parameters``, {node: {name: value}}) as ``<directory>/<name>``;
    returns the bag directory. ``name`` defaults to the law's name; ``compression``: the MCAP
    chunk compression (zstd, lz4 or none)."""
    trajectory = config.trajectory_from(parameters["trajectory"])
    names = list(log.joint_names)
    try:
        with BagWriter(directory, name or log.law, overwrite=overwrite, compression=compression) as bag:
            _add_topics(bag)
            documents = config_documents(parameters)
            for text in documents.values():
                bag.write(interface.CONFIG_TOPIC, messages.string_cdr(text), 0, 0)
            bag.write(interface.TRAJECTORY_TOPIC, messages.joint_trajectory_cdr(
                0, names, trajectory.times_ns.tolist(), trajectory.positions, trajectory.velocities,
                trajectory.accelerations), 0, 0)
            _write_steps(bag, log, names)
            bag.add_metadata(CONFIG_METADATA_NAME, documents)
    except BagError as error:
        raise BagExportError(str(error)) from None
    return bag.path


def _write_steps(bag, log, names):
    """The loop's messages in the layouts (and with the codec) the nodes publish them."""
    n = len(names)
    state = messages.FixedJointState(names, (n, n, n)).encode
    command = messages.FixedJointState(names, (0, 0, n)).encode
    internals = messages.FixedJointState(log.labels, (len(log.labels), 0, 0), frame_id=log.law).encode
    write = bag.write
    q, qd, taus, snapshots = (array.tolist() for array in (log.q, log.qd, log.tau, log.internals))
    previous = [0.0] * n
    for k, t in enumerate(log.t_ns.tolist()):
        tau = taus[k]
        write(interface.CLOCK_TOPIC, messages.clock_cdr(t), t, t)
        write(interface.JOINT_STATES_TOPIC, state(t, q[k], qd[k], previous), t, t)
        write(interface.JOINT_COMMAND_TOPIC, command(t, (), (), tau), t, t)
        write(interface.INTERNALS_TOPIC, internals(t, snapshots[k]), t, t)
        previous = tau
    if log.final_q is not None and log.t_ns.size:
        t = int(log.t_ns[-1]) + (int(log.t_ns[1] - log.t_ns[0]) if log.t_ns.size > 1 else 0)
        write(interface.CLOCK_TOPIC, messages.clock_cdr(t), t, t)
        write(interface.JOINT_STATES_TOPIC, state(t, log.final_q.tolist(), log.final_qd.tolist(), previous), t, t)
