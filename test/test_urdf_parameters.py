"""The URDF parameters of arm_sim and the controller (core/config/): ``robot_description`` XML
and the ``robot`` shortcut give the same model, joint names and effort limits come from the
URDF, the payload and mass scale change the plant only, and each misuse is one line naming it."""

import numpy as np
import pytest

from robust_pid_control.core import config
from robust_pid_control.core.robots import robot_urdf_path

pytestmark = pytest.mark.core

UR5_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
              "wrist_3_joint"]


def arm_sim(**values):
    return config.node_parameters("arm_sim", overrides=values)


def controller(**values):
    return config.node_parameters("controller", overrides=values)


def test_robot_description_xml_and_the_robot_shortcut_give_the_same_model():
    by_name = config.model_from(controller(robot="ur5"), "nominal")
    by_xml = config.model_from(controller(robot_description=robot_urdf_path("ur5").read_text()), "nominal")
    q = np.array([0.1, -1.0, 1.3, -0.4, 0.8, 0.2])
    assert np.array_equal(by_name.mass_matrix(q), by_xml.mass_matrix(q))
    assert by_xml.source == "robot_description"


def test_joint_names_and_effort_limits_come_from_the_urdf():
    values = controller(robot="ur5")
    assert config.joint_names(values) == UR5_JOINTS
    assert config.effort_limit(values) == [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
    assert config.effort_limit(controller(robot="ur5", effort_limit=[1.0] * 6)) == [1.0] * 6


def test_payload_and_mass_scale_change_the_plant_but_not_the_nominal_model():
    nominal = config.model_from(controller(robot="three_link_planar"), "nominal")
    plant = config.model_from(arm_sim(robot="three_link_planar", **{"payload.link": "tip", "payload.mass": 0.5,
                                                                   "plant.mass_scale": 2.0}), "plant")
    masses = plant.parameters().reshape(3, 10)[:, 0]
    assert masses.tolist() == pytest.approx([4.0, 3.0, 2.5])          # 2 × (2, 1.5, 1) + 0.5 on the tip
    assert nominal.parameters().reshape(3, 10)[:, 0].tolist() == [2.0, 1.5, 1.0]


@pytest.mark.parametrize(("values", "message"), [
    ({"robot": "ur5", "joint_names": ["a", "b"]},
     r"joint_names = \['a', 'b'\]: the URDF from .*ur5_robot.urdf has the joints \['shoulder_pan_joint'"),
    ({"robot": "ur5", "payload.mass": 1.0}, r"payload.mass = 1.0 needs payload.link"),
    ({"robot": "ur5", "payload.link": "hand", "payload.mass": 1.0}, r"payload.link = 'hand' is not a link"),
    ({"robot": "ur5", "locked_joints": "elbow"}, r"locked joint 'elbow' is not a joint"),
    ({"robot": "ur5", "plant.mass_scale": -1.0}, r"mass_scale = -1.0: must be a finite number > 0"),
    ({"robot_description": "<robot name='x'"}, r"URDF from robot_description does not parse"),
    ({"joint_names": ["a", "b", "c"]}, r"the model is a 2-joint arm \(set robot or robot_description"),
    ({"robot_description_topic": "/robot_description"}, r"only the nodes read the URDF from a topic"),
])
def test_misuse_is_one_line_naming_the_parameter(values, message):
    with pytest.raises(ValueError, match=message) as raised:
        config.arm_setup(arm_sim(**values))
    assert "\n" not in str(raised.value)


def test_locked_joints_remove_joints_by_name():
    values = controller(robot="three_link_planar", locked_joints="joint3")
    assert config.joint_names(values) == ["joint1", "joint2"]
