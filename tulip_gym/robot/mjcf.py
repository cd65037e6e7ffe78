"""Generate Tulip's MJCF (``tulip.xml``) from the parameter table.

The XML is written in MuJoCo Menagerie's style (default classes per joint and geom kind,
visual and collision geoms apart, a name on every joint, site, actuator and sensor), but its
numbers come from :mod:`tulip_gym.robot.params` only, so the table stays the one place they
are defined. Run ``python -m tulip_gym.robot.mjcf`` after changing the table; a test fails
while the committed file is stale.
"""

from __future__ import annotations

import math
from pathlib import Path

from tulip_gym.robot import params as P

ASSETS = Path(__file__).resolve().parent.parent / "envs" / "assets"
ROBOT_XML = ASSETS / "tulip.xml"
SCENE_XML = ASSETS / "scene.xml"


def _f(*values: float) -> str:
    return " ".join(f"{v:.10g}" for v in values)


def box_inertia(mass: float, half: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal inertia of a uniform box of half sizes ``half`` about its centre."""
    a, b, c = (2 * h for h in half)
    return (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12)


def _inertial(kind: str, pos: tuple[float, float, float]) -> str:
    mass = P.BODY_MASS.value[kind]
    inertia = box_inertia(mass, P.INERTIA_BOX.value[kind])
    return f'<inertial pos="{_f(*pos)}" mass="{mass:.10g}" diaginertia="{_f(*inertia)}"/>'


def _helper_inertial() -> str:
    m = P.HELPER_MASS.value
    i = m * 1e-4
    return f'<inertial pos="0 0 0" mass="{m:.10g}" diaginertia="{_f(i, i, i)}"/>'


def _joint(name: str, cls: str, mirror: float = 1.0, axis: str = "x") -> str:
    rng = P.JOINT_RANGE.value[name]
    attrs = f'name="{name}" class="{cls}"'
    if axis != "y":
        vec = {"x": (mirror, 0, 0), "z": (0, 0, mirror)}[axis]
        attrs += f' axis="{_f(*vec)}"'
    if rng is not None:
        attrs += f' range="{_f(*rng)}"'
    if name in P.DRIVEN_JOINTS:
        attrs += f' armature="{P.ARMATURE.value[name]:.10g}"'
    return f"<joint {attrs}/>"


def _leg(side: str) -> str:
    s = 1.0 if side == "left" else -1.0
    y = s * P.HIP_OFFSET_Y.value
    lu, ll, ha = P.UPPER_LEG_LENGTH.value, P.LOWER_LEG_LENGTH.value, P.ANKLE_HEIGHT.value
    fl, fw = P.FOOT_SIZE.value
    sole_x = fl / 2 - P.HEEL_TO_ANKLE.value
    st = P.SOLE_THICKNESS.value
    kr, kx = P.KNEE_CAP_RADIUS.value, P.KNEE_CAP_OFFSET_X.value
    return f"""
      <body name="{side}_hip" pos="{_f(0, y, 0)}">
        {_inertial("hip", (0, 0, 0))}
        {_joint(f"{side}_hip_z", "yaw", s, "z")}
        <geom class="visual" type="sphere" size="0.03" material="joint"/>
        <body name="{side}_hip_helper">
          {_helper_inertial()}
          {_joint(f"{side}_hip_x", "roll", s, "x")}
          <body name="{side}_upper_leg">
            {_inertial("upper_leg", (0, 0, -lu / 2))}
            {_joint(f"{side}_hip_y", "pitch", axis="y")}
            <geom class="visual" type="capsule" fromto="{_f(0, 0, 0, 0, 0, -lu)}" size="0.025"/>
            <body name="{side}_lower_leg" pos="{_f(0, 0, -lu)}">
              {_inertial("lower_leg", (0, 0, -ll / 2))}
              {_joint(f"{side}_knee", "pitch", axis="y")}
              <geom class="visual" type="capsule" fromto="{_f(0, 0, 0, 0, 0, -ll)}" size="0.022"/>
              <geom name="{side}_knee_cap" class="knee_cap" pos="{_f(kx, 0, 0)}" size="{kr:.10g}"/>
              <body name="{side}_ankle_helper" pos="{_f(0, 0, -ll)}">
                {_helper_inertial()}
                {_joint(f"{side}_ankle_y", "pitch", axis="y")}
                <body name="{side}_foot">
                  {_inertial("foot", (sole_x, 0, -ha / 2))}
                  {_joint(f"{side}_ankle_x", "passive_roll", s, "x")}
                  <geom class="visual" type="box" pos="{_f(sole_x, 0, -ha / 2)}" size="{_f(fl / 2, fw / 2, ha / 2 - st / 2)}" material="foot"/>
                  <geom name="{side}_sole" class="sole" pos="{_f(sole_x, 0, -ha + st / 2)}" size="{_f(fl / 2, fw / 2, st / 2)}"/>
                  <site name="{side}_ankle" size="0.01"/>
                  <site name="{side}_sole_touch" class="touch" pos="{_f(sole_x, 0, -ha + st / 2)}" size="{_f(fl / 2 + 0.002, fw / 2 + 0.002, st / 2 + 0.004)}"/>
                  <site name="{side}_sole_center" pos="{_f(0, 0, -ha)}" size="0.005"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>"""


def _arm(side: str) -> str:
    s = 1.0 if side == "left" else -1.0
    x, y, z = P.SHOULDER_POS.value
    lu, ll, e = P.ARM_UPPER_LENGTH.value, P.ARM_LOWER_LENGTH.value, P.ELBOW_ANGLE.value
    tip = (ll * math.sin(e), 0.0, -lu - ll * math.cos(e))
    com = ((tip[0]) / 2, 0.0, tip[2] / 2)
    return f"""
      <body name="{side}_arm" pos="{_f(x, s * y, z)}">
        {_inertial("arm", com)}
        {_joint(f"{side}_shoulder", "shoulder", axis="y")}
        <geom class="visual" type="capsule" fromto="{_f(0, 0, 0, 0, 0, -lu)}" size="0.015"/>
        <geom class="visual" type="capsule" fromto="{_f(0, 0, -lu, *tip)}" size="0.013"/>
        <geom name="{side}_arm_tip" class="arm_tip" pos="{_f(*tip)}" size="{P.ARM_TIP_RADIUS.value:.10g}"/>
        <site name="{side}_arm_tip" pos="{_f(*tip)}" size="0.005"/>
      </body>"""


def _actuators() -> str:
    lines = []
    for name in P.DRIVEN_JOINTS:
        kp, ki, kv = P.STAND_GAINS.value[name]
        lim = P.TORQUE_LIMIT.value[name]
        lines.append(
            f'    <pid name="{name}" joint="{name}" kp="{kp:.10g}" kv="{kv:.10g}" ki="{ki:.10g}" '
            f'imax="{P.PID_IMAX.value:.10g}" forcerange="{_f(-lim, lim)}"/>'
        )
    return "\n".join(lines)


def _sensors() -> str:
    lines = [
        '    <framequat name="torso_quat" objtype="site" objname="imu"/>',
        '    <gyro name="torso_gyro" site="imu"/>',
        '    <accelerometer name="torso_accel" site="imu"/>',
        '    <velocimeter name="torso_vel" site="imu"/>',
    ]
    for side in P.SIDES:
        lines += [
            f'    <force name="{side}_ankle_force" site="{side}_ankle"/>',
            f'    <torque name="{side}_ankle_torque" site="{side}_ankle"/>',
            f'    <touch name="{side}_foot_touch" site="{side}_sole_touch"/>',
        ]
    return "\n".join(lines)


def robot_xml() -> str:
    """Return the text of ``tulip.xml``."""
    rx, ry, rz = P.TORSO_ELLIPSOID.value
    zc = P.TORSO_COM_Z.value
    tc, dr = P.CONTACT_SOLREF.value
    mu = P.FRICTION.value
    lt, ld = P.ENDSTOP_SOLREF.value
    return f"""<!-- Generated by `python -m tulip_gym.robot.mjcf` from tulip_gym/robot/params.py: do not edit. -->
<mujoco model="tulip">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="{P.TIMESTEP.value:.10g}" integrator="implicitfast"/>

  <default>
    <default class="tulip">
      <joint type="hinge" axis="0 1 0" damping="{P.DRIVEN_DAMPING.value:.10g}" solreflimit="{_f(lt, ld)}"/>
      <default class="pitch"/>
      <default class="roll"/>
      <default class="yaw"/>
      <default class="shoulder"/>
      <default class="passive_roll">
        <joint stiffness="{P.ANKLE_SPRING.value:.10g}" springref="{P.ANKLE_SPRING_REST.value:.10g}" damping="{P.ANKLE_X_DAMPING.value:.10g}"/>
      </default>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0" material="body"/>
      </default>
      <default class="collision">
        <geom group="3" contype="1" conaffinity="0" condim="4" friction="{_f(*mu)}" solref="{_f(tc, dr)}" material="collision"/>
        <default class="sole"><geom type="box"/></default>
        <default class="knee_cap"><geom type="sphere"/></default>
        <default class="arm_tip"><geom type="sphere"/></default>
        <default class="torso_shell"><geom type="ellipsoid"/></default>
      </default>
      <default class="touch"><site type="box" group="4" rgba="0 1 0 0.2"/></default>
      <site group="5" rgba="1 0 0 1"/>
    </default>
  </default>

  <asset>
    <material name="body" rgba="0.85 0.85 0.9 1"/>
    <material name="joint" rgba="0.3 0.3 0.35 1"/>
    <material name="foot" rgba="0.2 0.2 0.25 1"/>
    <material name="collision" rgba="0.9 0.4 0.1 0.5"/>
  </asset>

  <worldbody>
    <body name="torso" pos="0 0 {P.LEG_LENGTH.value:.10g}" childclass="tulip">
      <freejoint name="root"/>
      {_inertial("torso", (0, 0, zc))}
      <geom class="visual" type="ellipsoid" pos="{_f(0, 0, zc)}" size="{_f(rx, ry, rz)}"/>
      <geom name="torso_shell" class="torso_shell" pos="{_f(0, 0, zc)}" size="{_f(rx, ry, rz)}"/>
      <site name="imu" pos="{_f(0, 0, zc)}" size="0.01"/>
      <camera name="track" mode="trackcom" pos="1.6 -1.6 0.4" xyaxes="0.707 0.707 0 -0.15 0.15 0.98"/>
{_arm("left")}{_arm("right")}{_leg("left")}{_leg("right")}
    </body>
  </worldbody>

  <actuator>
{_actuators()}
  </actuator>

  <sensor>
{_sensors()}
  </sensor>
</mujoco>
"""


def scene_xml() -> str:
    """Return the text of ``scene.xml``: the robot on a floor with light and sky."""
    tc, dr = P.CONTACT_SOLREF.value
    return f"""<!-- Generated by `python -m tulip_gym.robot.mjcf`: do not edit. -->
<mujoco model="tulip scene">
  <include file="tulip.xml"/>

  <statistic center="0 0 0.4" extent="1.2"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="135" elevation="-20" offwidth="1280" offheight="720"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="groundplane" contype="0" conaffinity="1" condim="4" friction="{_f(*P.FRICTION.value)}" solref="{_f(tc, dr)}"/>
  </worldbody>
</mujoco>
"""


def write() -> None:
    """Write ``tulip.xml`` and ``scene.xml`` into the assets folder."""
    ASSETS.mkdir(parents=True, exist_ok=True)
    ROBOT_XML.write_text(robot_xml())
    SCENE_XML.write_text(scene_xml())


if __name__ == "__main__":
    write()
    print(f"wrote {ROBOT_XML} and {SCENE_XML}")
