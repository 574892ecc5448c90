"""launch/experiment.launch.py's arguments (``name:=value`` strings) checked against
``LAUNCH_ARGUMENTS`` before any node starts."""

from pathlib import Path

from robust_pid_control.core.config.builders import ZERO_MEANS, seconds_or_zero
from robust_pid_control.core.config.files import load_parameter_file
from robust_pid_control.core.config.parameters import LAUNCH_ARGUMENTS
from robust_pid_control.core.delay import MAX_DELAY_PERIODS, delay_periods_from
from robust_pid_control.core.robots import ROBOTS, is_shipped, looks_like_path

_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def _launch_value(spec, text):
    if isinstance(spec.default, bool):
        if text.lower() in _TRUE + _FALSE:
            return text.lower() in _TRUE
        raise ValueError("must be true or false")
    if isinstance(spec.default, float):
        try:
            return seconds_or_zero(spec.name, float(text), ZERO_MEANS[spec.name])
        except ValueError:
            raise ValueError(f"must be a number of seconds >= 0 (0 = {ZERO_MEANS[spec.name]})") from None
    if spec.choices and text not in spec.choices:
        raise ValueError(f"must be one of {', '.join(spec.choices)}")
    return text


def launch_arguments(texts):
    """The launch file's arguments {name: value} from their strings, checked against
    ``LAUNCH_ARGUMENTS``; ``ValueError`` 'name:=value: rule' for the first bad one. A
    ``params_file`` must exist and be a valid parameter file (``load_parameter_file``)."""
    values = {}
    for spec in LAUNCH_ARGUMENTS:
        text = texts.get(spec.name, str(spec.default))
        try:
            values[spec.name] = _launch_value(spec, text)
        except ValueError as error:
            raise ValueError(f"{spec.name}:={text}: {error}") from None
    if values["command_delay"]:
        try:
            values["command_delay"] = delay_periods_from("command_delay", int(values["command_delay"]))
        except ValueError:
            raise ValueError(f"command_delay:={values['command_delay']}: must be an integer from 0 to "
                             f"{MAX_DELAY_PERIODS} ('' = the parameter files' value)") from None
    robot = values["robot"]
    if robot and not is_shipped(robot) and not (looks_like_path(robot) and Path(robot).is_file()):
        what = "no such file" if looks_like_path(robot) else f"must be one of {', '.join(ROBOTS)} or a URDF file path"
        raise ValueError(f"robot:={robot}: {what} ('' = the paper's arm)")
    if values["params_file"]:
        try:
            load_parameter_file(values["params_file"])
        except ValueError as error:
            raise ValueError(f"params_file:={values['params_file']}: {' '.join(str(error).split())}") from None
    return values

