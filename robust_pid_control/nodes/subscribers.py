"""When a publisher may send the first sample of a run: its subscribers are there and matched.

A count alone (``min_subscribers``) is not enough when the run must be complete in a bag: a
viewer (``ros2 topic echo``, Foxglove, a test's own reader) makes up the count while the
recorder's subscription is still being matched, and the recorder then misses the run's first
samples for good (volatile topics). So a publisher can also wait for named nodes: each must
subscribe, and every subscription the graph knows that the publisher can serve must be
matched (the graph may learn of a subscription before the publisher matches it).
"""

from robust_pid_control.nodes.runtime import ParameterError


def reader_node_name(name):
    """The hidden node through which node ``name`` subscribes (the recorder's, not spun): a
    leading underscore hides it from ``ros2 node list``; it counts as ``name`` here."""
    return f"_{name}_reader"


def node_names(values, key):
    """The node names of parameter ``key`` (string[]), each non-empty; ParameterError otherwise."""
    names = list(values[key])
    bad = [name for name in names if not name.strip() or " " in name]
    if bad:
        raise ParameterError(f"{key} = {names}: node names must be non-empty, without spaces "
                             "(relative to this node's namespace, or absolute: /ns/name)")
    return names


def _full_name(namespace, name):
    return f"{namespace.rstrip('/')}/{name}"


def _subscriber_names(namespace, name):
    """The full names under which node ``name`` (relative to ``namespace``, or absolute) may
    subscribe: its own and its hidden reader's."""
    if name.startswith("/"):
        namespace, _, name = name.rpartition("/")
    return {_full_name(namespace, name), _full_name(namespace, reader_node_name(name))}


def waiting_for(node, publisher, minimum, required_nodes=()):
    """What ``publisher`` still waits for before its first sample (one line), or None.

    ``minimum`` matched subscriptions, and a subscription of each of ``required_nodes`` (names
    relative to ``node``'s namespace, or absolute) with every compatible subscription the graph
    knows matched.
    """
    from rclpy.qos import QoSCompatibility, qos_check_compatible

    topic = publisher.topic_name
    have = publisher.get_subscription_count()
    if have < minimum:
        return f"waiting for {minimum} subscribers on {topic} (have {have})"
    if not required_nodes:
        return None
    endpoints = node.get_subscriptions_info_by_topic(topic)
    present = {_full_name(endpoint.node_namespace, endpoint.node_name) for endpoint in endpoints}
    missing = [name for name in required_nodes if not _subscriber_names(node.get_namespace(), name) & present]
    if missing:
        return f"waiting for {', '.join(missing)} to subscribe to {topic}"
    servable = sum(qos_check_compatible(publisher.qos_profile, endpoint.qos_profile)[0] != QoSCompatibility.ERROR
                   for endpoint in endpoints)
    if have < servable:
        return f"waiting for {topic} to match its {servable} subscribers (have {have})"
    return None
