"""A parameter value checked against the type of its spec's default, the one rule every path
uses: the nodes (on declaration and on every set), the CLIs' ``--config`` files and the launch's
``params_file`` — so ``gamma: "five"`` is refused by each with the same line naming ``gamma``.

Integers are accepted where a float is meant (``kp: [1000, 400]``); anything else of another
type is a ``ValueError`` 'name = value: must be of type T'. No rclpy here.
"""


def element(spec):
    """An example element of a list parameter (its declared element type, else double)."""
    if spec.element is not None:
        return spec.element
    return spec.default[0] if spec.default else 0.0


def type_name(default):
    """ROS's name of the type of ``default`` (bool, integer, double, string, double[], ...)."""
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "integer"
    if isinstance(default, float):
        return "double"
    if isinstance(default, str):
        return "string"
    return f"{type_name(default[0]) if default else 'double'}[]"


def _scalar(expected, value):
    """``value`` as the type of ``expected`` (int -> float allowed); raises TypeError."""
    if isinstance(expected, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(expected, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(expected, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif isinstance(expected, str) and isinstance(value, str):
        return value
    raise TypeError


def coerce(spec, value):
    """``value`` converted to the type of ``spec.default``; ``ValueError`` naming the parameter."""
    default = spec.default
    try:
        if isinstance(default, list):
            if value is None:  # rcl reads an empty YAML list (``ki: []``) as "not set"
                return []
            if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__iter__"):
                raise TypeError
            first = element(spec)
            return [_scalar(first, v) for v in value]
        return _scalar(default, value)
    except TypeError:
        expected = f"{type_name(element(spec))}[]" if isinstance(default, list) else type_name(default)
        raise ValueError(f"{spec.name} = {value!r}: must be of type {expected}") from None
