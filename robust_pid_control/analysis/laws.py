"""Which law a recorded run was under, and which of its settings matter.

A controller switched at run time publishes its internals with the new law's name (the
messages' frame_id), so a bag holds law segments: [(law, first stamp ns)] in time order.
A run (or the window of it a comparison keeps) is labelled by the laws in force over the
analysed window — ``adaptive_pd_known→robust_adaptive_pid_known`` when it was switched inside
it — never by the last law alone.
"""

from robust_pid_control.core.laws import LAWS

SWITCH_ARROW = "→"


def segments_from_frames(stamps_ns, frame_ids):
    """[(law, first stamp ns)] of the runs of equal frame_id in time-ordered internals."""
    segments = []
    for stamp, law in zip(stamps_ns.tolist(), frame_ids.tolist(), strict=True):
        if law and (not segments or segments[-1][0] != law):
            segments.append((str(law), int(stamp)))
    return segments


def segments_in_window(segments, start_ns, end_ns):
    """[(law, from ns, to ns)] of the segments that overlap ``start_ns`` … ``end_ns``, clipped to it.

    A segment lasts from its first stamp to the next one's; the first also covers any earlier
    samples (the controller published its law from its first step)."""
    result = []
    for index, (law, first) in enumerate(segments):
        low = first if index else start_ns
        high = segments[index + 1][1] if index + 1 < len(segments) else end_ns + 1  # exclusive
        if low <= end_ns and high > start_ns:
            result.append((law, max(low, start_ns), min(high, end_ns)))
    return result


def window_label(segments, start_ns, end_ns, fallback):
    """The laws in force over the window, joined by →; ``fallback`` when the bag names none."""
    laws = [law for law, _, _ in segments_in_window(segments, start_ns, end_ns)]
    return SWITCH_ARROW.join(laws) if laws else fallback


def describe_segments(window):
    """"pd_gravity for 0–1.2 s, then robust_adaptive_pid_known for 1.2–2 s"."""
    return ", then ".join(f"{law} for {begin * 1e-9:.4g}–{end * 1e-9:.4g} s" for law, begin, end in window)


# The settings each kind of law reads (core.laws: ControlLaw._validate and its subclasses').
ADAPTIVE_SETTINGS = ("gamma", "phi", "parameterization")
INTEGRAL_SETTINGS = ("ki",)
KNOWN_BOUND_SETTINGS = ("bound", "boundary_layer")
UNKNOWN_BOUND_SETTINGS = ("lambda1", "lambda2", "epsilon_floor", "bound_leakage")
LAW_SETTINGS = ADAPTIVE_SETTINGS + INTEGRAL_SETTINGS + KNOWN_BOUND_SETTINGS + UNKNOWN_BOUND_SETTINGS


def settings_of(law):
    """The law settings ``law`` reads, of ``LAW_SETTINGS`` (all of them for an unknown law name)."""
    cls = LAWS.get(law)
    if cls is None:
        return set(LAW_SETTINGS)
    used = set()
    if cls.adaptive:
        used.update(ADAPTIVE_SETTINGS)
        used.update(UNKNOWN_BOUND_SETTINGS if cls.bound_adaptive else KNOWN_BOUND_SETTINGS)
    if cls.integral:
        used.update(INTEGRAL_SETTINGS)
    return used


KEY_SETTINGS = {
    "controller": ("law", "control_period", "kp", "kd", "ki", "gamma", "phi", "parameterization", "bound", "lambda1",
                   "lambda2", "boundary_layer", "epsilon_floor", "bound_leakage"),
    "arm_sim": ("mode", "disturbance.type", "rk4_substeps", "duration"),
    "trajectory": ("reference.type", "duration"),
}


def key_settings(run):
    """[(node.name, value)] of the settings worth printing above the metrics table: the law
    settings only of the law(s) the run was under (no gamma, phi, bound for pd_gravity)."""
    used = set().union(*(settings_of(law) for law in run.law.split(SWITCH_ARROW)))
    result = []
    for node, names in KEY_SETTINGS.items():
        parameters = run.parameters.get(node, {})
        result.extend((f"{node}.{name}", parameters[name]) for name in names
                      if name in parameters and (node != "controller" or name not in LAW_SETTINGS or name in used))
    return result
