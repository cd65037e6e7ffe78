"""Generate Tulip's MJCF (``tulip.xml``) from the parameter table.

The XML is written in MuJoCo Menagerie's style (default classes per joint and geom kind,
visual and collision geoms apart, a name on every joint, site, actuator and sensor), but its
numbers come from :mod:`tulip_gym.robot.params` only, so the table stays the one place they
are defined. Run ``python -m tulip_gym.robot.mjcf`` after changing the table; a test fails
while the committed file is stale.

The robot file also carries named keyframes (:data:`KEYFRAMES`), so that any MuJoCo tool (the
viewer's key list, ``mujoco.mj_resetDataKeyframe``) can reset to the envs' start states: the
generator builds the model once without them, poses it the way the envs' ``reset_model`` does
with zero reset noise (root orientation, joint angles, then ``TulipModel.place_on_floor``) and
writes the resulting ``qpos`` exactly (shortest round-trip decimals), with ``ctrl`` holding the
pose (the PID servos' position setpoints at the pose's angles, velocity setpoints zero).

Only physics numbers belong to the table; what a viewer draws and nothing else (the radii of
the visual geoms, the sizes of the marker sites, the tracking camera) is named below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from tulip_gym.robot import params as P

ASSETS = Path(__file__).resolve().parent.parent / "envs" / "assets"
ROBOT_XML = ASSETS / "tulip.xml"
SCENE_XML = ASSETS / "scene.xml"

# ---- Visual-only constants: group-2 geoms have density 0 and no contacts, sites are read for
# their position (the touch sites' size is physics: ``params.TOUCH_SITE_MARGIN``) ----
#: Radii [m] of the visual spheres and capsules of the limbs.
VISUAL_RADIUS: dict[str, float] = {"hip": 0.03, "upper_leg": 0.025, "lower_leg": 0.022,
                                   "upper_arm": 0.015, "forearm": 0.013}
#: Marker radii [m] of the sites (the IMU, the ankle force/torque sensors, reference points).
SITE_SIZE: dict[str, float] = {"imu": 0.01, "ankle": 0.01, "sole_center": 0.005,
                               "arm_tip": 0.005}
#: The ``track`` camera (mode trackcom): position from the robot's COM [m] and its x/y axes.
TRACK_CAMERA_POS: tuple[float, float, float] = (1.6, -1.6, 0.4)
TRACK_CAMERA_XYAXES: tuple[float, ...] = (0.707, 0.707, 0.0, -0.15, 0.15, 0.98)

#: The keyframes of ``tulip.xml``: TulipStand-v0's start (``stand_pose`` upright on the
#: floor) and TulipGetUp-v0's (``getup_prone_pose``, lying face down). TulipWalk-v0's start
#: (the gait controller's bent-knee ``standing_pose()``) has none: the model's own servo gains
#: (``stand_gains``; the walk env sets ``walk_gains``) do not hold it: in 1 s it sinks 1 cm
#: and slides 5 cm back.
KEYFRAMES: tuple[str, ...] = ("stand", "prone")


def _f(*values: float) -> str:
    """Numbers for an XML attribute, 10 significant digits (the table's precision)."""
    return " ".join(f"{v:.10g}" for v in values)


def _exact(values: np.ndarray) -> str:
    """Numbers for an XML attribute that parse back to the same doubles (shortest repr)."""
    return " ".join(repr(float(v)) for v in values)


def box_inertia(mass: float, half: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal inertia of a uniform box of half sizes ``half`` about its centre."""
    a, b, c = (2 * h for h in half)
    return (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12)


def _inertial(kind: str, pos: tuple[float, float, float]) -> str:
    mass = P.BODY_MASS.value[kind]
    inertia = box_inertia(mass, P.INERTIA_BOX.value[kind])
    return f'<inertial pos="{_f(*pos)}" mass="{mass:.10g}" diaginertia="{_f(*inertia)}"/>'


def _helper_inertial() -> str:
    """The massless-in-the-thesis helper bodies between stacked joints (ch. 2.1.1)."""
    m = P.HELPER_MASS.value
    i = m * P.HELPER_GYRATION_RADIUS.value ** 2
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
    pad, pad_z = P.TOUCH_SITE_MARGIN.value
    r = VISUAL_RADIUS
    return f"""
      <body name="{side}_hip" pos="{_f(0, y, 0)}">
        {_inertial("hip", (0, 0, 0))}
        {_joint(f"{side}_hip_z", "yaw", s, "z")}
        <geom class="visual" type="sphere" size="{r['hip']:.10g}" material="joint"/>
        <body name="{side}_hip_helper">
          {_helper_inertial()}
          {_joint(f"{side}_hip_x", "roll", s, "x")}
          <body name="{side}_upper_leg">
            {_inertial("upper_leg", (0, 0, -lu / 2))}
            {_joint(f"{side}_hip_y", "pitch", axis="y")}
            <geom class="visual" type="capsule" fromto="{_f(0, 0, 0, 0, 0, -lu)}" size="{r['upper_leg']:.10g}"/>
            <body name="{side}_lower_leg" pos="{_f(0, 0, -lu)}">
              {_inertial("lower_leg", (0, 0, -ll / 2))}
              {_joint(f"{side}_knee", "pitch", axis="y")}
              <geom class="visual" type="capsule" fromto="{_f(0, 0, 0, 0, 0, -ll)}" size="{r['lower_leg']:.10g}"/>
              <geom name="{side}_knee_cap" class="knee_cap" pos="{_f(kx, 0, 0)}" size="{kr:.10g}"/>
              <body name="{side}_ankle_helper" pos="{_f(0, 0, -ll)}">
                {_helper_inertial()}
                {_joint(f"{side}_ankle_y", "pitch", axis="y")}
                <body name="{side}_foot">
                  {_inertial("foot", (sole_x, 0, -ha / 2))}
                  {_joint(f"{side}_ankle_x", "passive_roll", s, "x")}
                  <geom class="visual" type="box" pos="{_f(sole_x, 0, -ha / 2)}" size="{_f(fl / 2, fw / 2, ha / 2 - st / 2)}" material="foot"/>
                  <geom name="{side}_sole" class="sole" pos="{_f(sole_x, 0, -ha + st / 2)}" size="{_f(fl / 2, fw / 2, st / 2)}"/>
                  <site name="{side}_ankle" size="{SITE_SIZE['ankle']:.10g}"/>
                  <site name="{side}_sole_touch" class="touch" pos="{_f(sole_x, 0, -ha + st / 2)}" size="{_f(fl / 2 + pad, fw / 2 + pad, st / 2 + pad_z)}"/>
                  <site name="{side}_sole_center" pos="{_f(0, 0, -ha)}" size="{SITE_SIZE['sole_center']:.10g}"/>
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
    r = VISUAL_RADIUS
    return f"""
      <body name="{side}_arm" pos="{_f(x, s * y, z)}">
        {_inertial("arm", com)}
        {_joint(f"{side}_shoulder", "shoulder", axis="y")}
        <geom class="visual" type="capsule" fromto="{_f(0, 0, 0, 0, 0, -lu)}" size="{r['upper_arm']:.10g}"/>
        <geom class="visual" type="capsule" fromto="{_f(0, 0, -lu, *tip)}" size="{r['forearm']:.10g}"/>
        <geom name="{side}_arm_tip" class="arm_tip" pos="{_f(*tip)}" size="{P.ARM_TIP_RADIUS.value:.10g}"/>
        <site name="{side}_arm_tip" pos="{_f(*tip)}" size="{SITE_SIZE['arm_tip']:.10g}"/>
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
    # the whole robot's COM and its velocity (the torso's subtree): the walk task's distance
    # and speed, computed with every step (the batch does not run mj_subtreeVel on demand)
    lines += [
        '    <subtreecom name="robot_com" body="torso"/>',
        '    <subtreelinvel name="robot_com_vel" body="torso"/>',
    ]
    return "\n".join(lines)


@dataclass(frozen=True)
class KeyPose:
    """A start pose as the envs set it before ``place_on_floor``: the root's orientation
    (w, x, y, z) and the 14 joint angles in thesis order [rad]."""

    name: str
    root_quat: np.ndarray
    joints: np.ndarray


def _pitch_quat(angle: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation by ``angle`` about +y."""
    return np.array([math.cos(angle / 2), 0.0, math.sin(angle / 2), 0.0])


def key_poses() -> tuple[KeyPose, ...]:
    """The poses of :data:`KEYFRAMES`, from the table as the envs read it: ``stand_pose``
    upright; ``getup_prone_pose`` on the driven joints (one angle per joint kind, both
    sides), passive ankles 0 and the root pitched +90 deg about y (torso front down, head
    forward), as the pose's note says. ``tests/test_keyframes.py`` checks each against its
    env's reset, which defines the same poses in tulip_gym/envs and tulip_gym/control."""
    prone = P.GETUP_PRONE_POSE.value
    poses = (
        KeyPose("stand", _pitch_quat(0.0), np.array([P.STAND_POSE.value[n] for n in P.JOINT_NAMES])),
        KeyPose("prone", _pitch_quat(math.pi / 2),
                np.array([prone[n.split("_", 1)[1]] for n in P.DRIVEN_JOINTS]
                         + [0.0] * len(P.PASSIVE_JOINTS))),
    )
    assert tuple(p.name for p in poses) == KEYFRAMES
    return poses


def _keyframes_xml(model: mujoco.MjModel) -> str:
    """The ``<keyframe>`` element for ``model`` (the robot compiled without keyframes): each
    pose placed on the floor with the envs' code, its ``ctrl`` holding the pose."""
    from tulip_gym.robot.model import TulipModel  # model.py imports this module

    robot = TulipModel(model)
    data = mujoco.MjData(model)
    root = robot.root_qpos_adr
    n_driven = len(P.DRIVEN_JOINTS)
    lines = ["  <keyframe>"]
    for pose in key_poses():
        mujoco.mj_resetData(model, data)  # qpos0: the root at (0, 0, leg_length)
        data.qpos[root + 3 : root + 7] = pose.root_quat
        robot.set_qpos(data, pose.joints)
        robot.place_on_floor(data)
        robot.set_setpoints(data, pose.joints[:n_driven], np.zeros(n_driven))
        lines.append(f'    <key name="{pose.name}" qpos="{_exact(data.qpos)}" '
                     f'ctrl="{_exact(data.ctrl)}"/>')
    lines.append("  </keyframe>")
    return "\n".join(lines) + "\n"


def robot_xml() -> str:
    """Return the text of ``tulip.xml``: the robot, then its keyframes (computed on the robot
    compiled without them)."""
    body = _robot_xml_without_keyframes()
    keyframes = _keyframes_xml(mujoco.MjModel.from_xml_string(body))
    end = "</mujoco>\n"
    assert body.endswith(end)
    return body[: -len(end)] + "\n" + keyframes + end


def _robot_xml_without_keyframes() -> str:
    """The robot's MJCF: defaults, bodies, actuators and sensors."""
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
      <site name="imu" pos="{_f(0, 0, zc)}" size="{SITE_SIZE['imu']:.10g}"/>
      <camera name="track" mode="trackcom" pos="{_f(*TRACK_CAMERA_POS)}" xyaxes="{_f(*TRACK_CAMERA_XYAXES)}"/>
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
