"""The tabletop scene shared by every task: one MJCF, so that one encoder serves all tasks.

Frame: metres, table surface at z = 0, x to the camera's right, y away from the camera.
The robot is a gantry-style arm whose wrist column hangs from above, ending in a
two-finger parallel gripper. The "end effector" (``ee_pos``) is the point between the
fingertips, site ``tip``.
"""

from __future__ import annotations

import math

import numpy as np

# Table top half-extents (the visible table is this box).
TABLE_HALF = (0.32, 0.22)
# Where the tip may go: the bounded workspace of the env.
WORKSPACE_LOW = np.array([-0.24, -0.15, 0.008])
WORKSPACE_HIGH = np.array([0.24, 0.15, 0.18])
# Every episode (tasks and exploration) starts from this tip position.
HOME_POS = np.array([0.0, -0.02, 0.12])

OBJECT_RADIUS = 0.02
# The "first half" of the table, away from the bin, where the cylinder starts (both tasks).
OBJECT_X_RANGE = (-0.19, -0.04)
OBJECT_Y_RANGE = (-0.12, 0.12)
OBJECT_HALF_HEIGHT = 0.022
BIN_POS = np.array([0.17, 0.02, 0.0])
BIN_INNER_RADIUS = 0.055
BIN_HEIGHT = 0.06
PUSH_TARGET_POS = np.array([0.04, 0.0, 0.0])
PUSH_TARGET_RADIUS = 0.04

FINGER_OPEN = 0.028  # finger joint travel when open (m)


def _bin_walls(n: int = 12) -> str:
    """A ring of boxes: MuJoCo has no hollow cylinder primitive.

    Collision bits: the bin collides with the object (bit 4) but not with the gripper, so the
    arm never snags on the rim; the real arm's operator steered clear of it.
    """
    wall_t = 0.005
    r = BIN_INNER_RADIUS + wall_t
    half_len = r * math.tan(math.pi / n) + 0.002
    geoms = []
    for i in range(n):
        a = 2 * math.pi * i / n
        x, y = r * math.cos(a), r * math.sin(a)
        geoms.append(
            f'<geom type="box" size="{wall_t} {half_len:.4f} {BIN_HEIGHT / 2}" '
            f'pos="{x:.4f} {y:.4f} {BIN_HEIGHT / 2}" euler="0 0 {a:.4f}" material="bin" contype="4" conaffinity="4"/>'
        )
    return "\n        ".join(geoms)


def scene_xml(image_size: int = 64) -> str:
    """Return the MJCF of the scene. ``image_size`` sizes the offscreen buffer."""
    buf = max(256, image_size)
    tx, ty = TABLE_HALF
    return f"""
<mujoco model="b2m-tabletop">
  <compiler angle="radian"/>
  <option timestep="0.005" gravity="0 0 -9.81" cone="elliptic" impratio="5"/>
  <visual>
    <global offwidth="{buf}" offheight="{buf}"/>
    <!-- Shadows and multisampling off (they cost ~45 ms a frame on the CPU renderer); cylinders and
         capsules tessellated at 16 x 8 instead of 28 x 16: at 64 px the frame changes by 0.07/255 on
         average and renders ~30% faster. -->
    <quality shadowsize="0" offsamples="0" numslices="16" numstacks="8"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>
  <asset>
    <material name="floor" rgba="0.35 0.37 0.40 1"/>
    <material name="table" rgba="0.78 0.66 0.50 1"/>
    <material name="object" rgba="0.95 0.45 0.08 1"/>
    <material name="bin" rgba="0.95 0.85 0.15 1"/>
    <material name="target" rgba="0.45 0.80 0.45 1"/>
    <material name="robot" rgba="0.85 0.86 0.88 1"/>
    <material name="finger" rgba="0.15 0.15 0.18 1"/>
    <material name="frame" rgba="0.30 0.32 0.36 1"/>
  </asset>
  <default>
    <geom friction="0.5 0.01 0.001" solref="0.01 1"/>
  </default>
  <worldbody>
    <light pos="0 -0.3 1.2" dir="0 0.3 -1" diffuse="0.6 0.6 0.6" castshadow="false"/>
    <camera name="front" pos="0 -0.60 0.68" xyaxes="1 0 0 0 0.743 0.669" fovy="45"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="2 2 0.1" material="floor"/>
    <geom name="table" type="box" pos="0 0 -0.02" size="{tx} {ty} 0.02" material="table"/>
    <geom name="target_patch" type="cylinder" pos="{PUSH_TARGET_POS[0]} {PUSH_TARGET_POS[1]} 0.0005"
          size="{PUSH_TARGET_RADIUS} 0.0005" material="target" contype="0" conaffinity="0"/>
    <!-- gantry frame behind the table: the fixed part of the robot -->
    <geom type="box" pos="-0.36 0.30 0.22" size="0.02 0.02 0.26" material="frame" contype="0" conaffinity="0"/>
    <geom type="box" pos="0.36 0.30 0.22" size="0.02 0.02 0.26" material="frame" contype="0" conaffinity="0"/>
    <geom type="box" pos="0 0.30 0.47" size="0.38 0.025 0.025" material="frame" contype="0" conaffinity="0"/>
    <!-- A blob shadow under the gripper: a cheap stand-in for cast shadows (which cost ~45 ms
         a frame). It gives the camera the height cue that real shadows give. -->
    <body name="shadow" mocap="true" pos="0 0 0.0008">
      <geom name="shadow" type="cylinder" size="0.022 0.0004" rgba="0.1 0.08 0.06 0.55" contype="0" conaffinity="0"/>
    </body>
    <body name="bin" pos="{BIN_POS[0]} {BIN_POS[1]} 0">
        {_bin_walls()}
    </body>
    <body name="object" pos="-0.1 0 {OBJECT_HALF_HEIGHT}">
      <freejoint name="object"/>
      <geom name="object" type="cylinder" size="{OBJECT_RADIUS} {OBJECT_HALF_HEIGHT}" mass="0.05"
            material="object" condim="4" contype="5" conaffinity="5"/>
    </body>
    <body name="gripper" pos="0 0 0" gravcomp="1">
      <joint name="gx" type="slide" axis="1 0 0" damping="40"/>
      <joint name="gy" type="slide" axis="0 1 0" damping="40"/>
      <joint name="gz" type="slide" axis="0 0 1" damping="40"/>
      <site name="tip" pos="0 0 0" size="0.004" rgba="1 0 0 0"/>
      <geom name="palm" type="box" pos="0 0 0.058" size="0.036 0.014 0.008" material="robot" mass="0.3"/>
      <geom name="wrist" type="capsule" fromto="0 0 0.07 0 0 0.16" size="0.016" material="robot" mass="0.2"/>
      <geom name="forearm" type="capsule" fromto="0 0 0.16 0 0.30 0.47" size="0.022" material="robot"
            mass="0.1" contype="0" conaffinity="0"/>
      <body name="finger_l" pos="-0.006 0 0" gravcomp="1">
        <joint name="finger_l" type="slide" axis="-1 0 0" range="0 {FINGER_OPEN}" damping="5"/>
        <geom name="finger_l" type="box" pos="-0.005 0 0.027" size="0.005 0.011 0.025" material="finger"
              mass="0.02" condim="4" friction="1.0 0.01 0.001"/>
      </body>
      <body name="finger_r" pos="0.006 0 0" gravcomp="1">
        <joint name="finger_r" type="slide" axis="1 0 0" range="0 {FINGER_OPEN}" damping="5"/>
        <geom name="finger_r" type="box" pos="0.005 0 0.027" size="0.005 0.011 0.025" material="finger"
              mass="0.02" condim="4" friction="1.0 0.01 0.001"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="gripper" body2="finger_l"/>
    <exclude body1="gripper" body2="finger_r"/>
  </contact>
  <equality>
    <weld name="grasp" body1="gripper" body2="object" active="false" solref="0.01 1"/>
  </equality>
  <actuator>
    <position name="ax" joint="gx" kp="1500" ctrlrange="-1 1"/>
    <position name="ay" joint="gy" kp="1500" ctrlrange="-1 1"/>
    <position name="az" joint="gz" kp="1500" ctrlrange="-1 1"/>
    <position name="afl" joint="finger_l" kp="60" ctrlrange="0 {FINGER_OPEN}"/>
    <position name="afr" joint="finger_r" kp="60" ctrlrange="0 {FINGER_OPEN}"/>
  </actuator>
</mujoco>
"""
