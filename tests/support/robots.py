"""The robots the tests load: the paper's arm, example-robot-data's, and made-up chains."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ARM_URDF = REPO / "urdf" / "exo_arm.urdf"


def erd_robots() -> Path:
    """The folder of example-robot-data's robots."""
    share = importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")
    return Path(str(share)) / "example-robot-data" / "robots"


ROBOTS = {
    "exo_arm": ARM_URDF,
    "double_pendulum": erd_robots() / "double_pendulum_description/urdf/double_pendulum.urdf",
    "finger_edu": erd_robots() / "finger_edu_description/robots/finger_edu.urdf",
    "ur5": erd_robots() / "ur_description/urdf/ur5_robot.urdf",
}

# A chain with a prismatic joint, joint origins with rotations and off-axis mass centres:
# none of the example robots has a prismatic joint in a serial chain.
RPR_URDF = """<?xml version="1.0"?>
<robot name="rpr">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.1 0.02 0.3" rpy="0.3 0.1 -0.2"/><mass value="2.0"/>
    <inertia ixx="0.05" ixy="0.001" ixz="-0.002" iyy="0.04" iyz="0.003" izz="0.03"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.0 -0.05 0.1" rpy="-0.4 0.2 0.9"/><mass value="1.2"/>
    <inertia ixx="0.02" ixy="0.0" ixz="0.001" iyy="0.025" iyz="0.0" izz="0.01"/></inertial></link>
  <link name="l2b"><inertial><origin xyz="0.05 0.0 0.0"/><mass value="0.3"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.2 0.01 -0.03" rpy="0.5 0.0 0.1"/><mass value="0.8"/>
    <inertia ixx="0.01" ixy="0.0005" ixz="0.0" iyy="0.012" iyz="0.0" izz="0.006"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0.0 0.0 0.1" rpy="0.1 -0.2 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.2 0.1 0.4" rpy="0.7 0.0 -0.5"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-0.5" upper="0.5" effort="10" velocity="1"/></joint>
  <joint name="j2_fixed" type="fixed"><parent link="l2"/><child link="l2b"/>
    <origin xyz="0.0 0.1 0.0" rpy="0 0.3 0"/></joint>
  <joint name="j3" type="revolute"><parent link="l2b"/><child link="l3"/>
    <origin xyz="0.1 0.0 0.2" rpy="0.0 0.4 0.2"/><axis xyz="0.0 1.0 1.0"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
</robot>
"""

ARM7 = REPO / "urdf" / "exo_arm7.urdf"
#: The final pose of the seven-joint sessions.
Q_FINAL7 = [0.6, 0.4, 0.0, 0.8, 0.0, 0.0, 0.0]
#: A scenario on the seven-joint arm: 1 s at 4 ms, patient masses x 1.2.
SEVEN_JOINT_CONFIG = f"""
[arm]
urdf = "{ARM7}"
[run]
duration = 1.0
dt = 0.004
[reference]
q_final = {Q_FINAL7}
[feedback]
kp = 225.0
kv = 30.0
[nonlinear]
patient_mass_factor = 1.2
"""


def four_joint_urdf(folder) -> str:
    """A four-joint arm (shoulder abduction and flexion, elbow, wrist deviation) as a URDF."""
    from dataclasses import replace

    from exo_ilc.arm import arm_from_anthropometry
    from exo_ilc.urdf import write_arm_urdf

    seven = arm_from_anthropometry(joints=7)
    by_name = {j.name: j for j in seven.joints}
    upper, fore = by_name["shoulder_internal_rotation"].child, by_name["forearm_pronation"].child
    joints = (
        by_name["shoulder_abduction"],
        replace(by_name["shoulder_flexion"], child=upper),
        replace(by_name["elbow_flexion"], child=fore),
        by_name["wrist_radial_deviation"],
    )
    return str(write_arm_urdf(replace(seven, joints=joints, name="arm4"), folder / "arm4.urdf"))
