"""The one table of Tulip's numbers.

Every physical number of the robot and its simulation is defined here exactly once, with its
unit and its source: a section of the thesis (P. Daemen, "ZMP based control in 3D passive
dynamic walking", MSc report, University of Twente, 2008) or ``assumption`` with the reason.
The MJCF in ``tulip_gym/envs/assets/`` is *generated* from this table
(``python -m tulip_gym.robot.mjcf``), and ``docs/parameters.md`` is rendered from it
(``python -m tulip_gym.robot.params``); tests check that both are up to date.

Conventions (assumption, chosen so that the thesis' posture tables carry over unchanged):
world and body frames are x forward, y left, z up. At all-zero joint angles the robot stands
straight with its arms hanging down. Pitch joints (``ankle_y``, ``knee``, ``hip_y``,
``shoulder``) turn about +y on both sides, so knee > 0 flexes the knee, hip_y < 0 lifts the
thigh forward, ankle_y < 0 lifts the toes and shoulder > 0 swings the arm backwards (180 deg
is straight overhead). Roll and yaw joints (``hip_x``, ``hip_z``, ``ankle_x``) are mirrored:
the left side turns about +x/+z, the right side about -x/-z, so one angle means the same
motion on both sides (hip_x > 0 abducts, hip_z > 0 turns the toes outwards, ankle_x < 0 tilts
the shank inwards over a flat foot, i.e. the splayed-leg stance of the compass walker).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = [
    "Quantity",
    "TABLE",
    "SIDES",
    "LIMB_JOINTS",
    "JOINT_NAMES",
    "DRIVEN_JOINTS",
    "PASSIVE_JOINTS",
    "render_markdown",
]

DEG = math.pi / 180.0


@dataclass(frozen=True)
class Quantity:
    """One entry of the table: a value (scalar, tuple or per-joint dict), its unit and source."""

    name: str
    value: Any
    unit: str
    source: str
    note: str = ""


TABLE: dict[str, Quantity] = {}


def _q(name: str, value: Any, unit: str, source: str, note: str = "") -> Quantity:
    if name in TABLE:
        raise ValueError(f"parameter {name!r} is defined twice")
    quantity = Quantity(name, value, unit, source, note)
    TABLE[name] = quantity
    return quantity


# --------------------------------------------------------------------------------------
# Joints: names and order (app. E.6, F)
# --------------------------------------------------------------------------------------
SIDES: tuple[str, str] = ("left", "right")
LIMB_JOINTS: tuple[str, ...] = ("ankle_y", "knee", "hip_y", "hip_x", "hip_z", "shoulder")
DRIVEN_JOINTS: tuple[str, ...] = tuple(f"{s}_{j}" for s in SIDES for j in LIMB_JOINTS)
PASSIVE_JOINTS: tuple[str, ...] = ("left_ankle_x", "right_ankle_x")
#: The thesis' 14-vector order: per side ankle_y, knee, hip_y, hip_x, hip_z, shoulder (left,
#: then right), then the two passive ankle rolls (app. E.6, F).
JOINT_NAMES: tuple[str, ...] = DRIVEN_JOINTS + PASSIVE_JOINTS


def _per_joint(values: dict[str, Any]) -> dict[str, Any]:
    """Expand a dict keyed by limb joint kind (``knee``) to every side's joint name."""
    out: dict[str, Any] = {}
    for side in SIDES:
        for kind, value in values.items():
            out[f"{side}_{kind}"] = value
    return out


# --------------------------------------------------------------------------------------
# Mass and geometry (ch. 2, ch. 4, app. E.1)
# --------------------------------------------------------------------------------------
TOTAL_MASS = _q("total_mass", 11.6, "kg", "ch. 4 §IV-A (table I says 11.5)",
                "sum of the body masses below; a test checks it")
LEG_LENGTH = _q("leg_length", 0.48, "m", "ch. 4 table I", "hip axis to sole at zero angles")
GRAVITY = _q("gravity", 9.81, "m/s^2", "ch. 4 (g in eq. 8, 13)")

BODY_MASS = _q(
    "body_mass",
    {"torso": 4.6, "arm": 0.3, "hip": 0.4, "upper_leg": 1.3, "lower_leg": 1.0, "foot": 0.5},
    "kg",
    "assumption: app. A (lost) gave the masses; split of the 11.6 kg so that the torso carries "
    "the ankle motors (§2.2.1) and the battery, legs the other motors",
    "11 bodies with mass: torso, 2 arms, per leg hip, upper leg, lower leg, foot; the "
    "4 helper bodies between the hip and ankle joints are massless (ch. 2.1.1)",
)
HELPER_MASS = _q("helper_mass", 1e-4, "kg", "assumption: ch. 2.1.1 'negligible mass'",
                 "MuJoCo needs a positive mass on a body with joints; 0.1 g, 0.001 % of total")
HELPER_GYRATION_RADIUS = _q("helper_gyration_radius", 0.01, "m", "assumption: ch. 2.1.1 "
                            "'negligible mass' gives no inertia; MuJoCo needs a positive one",
                            "each helper body's principal inertias are helper_mass x r^2 "
                            "(1e-8 kg m^2): a 0.1 g point 1 cm from the joint axes")
#: Half sizes of the boxes whose inertia each body is given (uniform box about the COM).
INERTIA_BOX = _q(
    "inertia_box",
    {"torso": (0.04, 0.12, 0.12), "arm": (0.015, 0.015, 0.12), "hip": (0.03, 0.03, 0.03),
     "upper_leg": (0.03, 0.03, 0.12), "lower_leg": (0.025, 0.025, 0.10),
     "foot": (0.09, 0.065, 0.02)},
    "m",
    "assumption: inertias of app. A are lost; uniform boxes of the link's outline",
)

HIP_OFFSET_Y = _q("hip_offset_y", 0.07, "m", "assumption: hip half-width; feet 0.13 m wide "
                  "(app. E.1.4) leave 0.01 m between the soles")
TORSO_COM_Z = _q("torso_com_z", 0.14, "m", "assumption: torso COM above the hip axis")
TORSO_ELLIPSOID = _q("torso_ellipsoid", (0.03, 0.125, 0.1185), "m", "app. E.1.3",
                     "contact ellipsoid radii (x, y, z), centred on the torso COM")
SHOULDER_POS = _q("shoulder_pos", (0.0, 0.145, 0.25), "m",
                  "assumption: at the top corners of the torso ellipsoid (x, +-y, z above hip)")
UPPER_LEG_LENGTH = _q("upper_leg_length", 0.24, "m", "assumption: hip to knee; "
                      "with the two below sums to the leg length 0.48 m")
LOWER_LEG_LENGTH = _q("lower_leg_length", 0.20, "m", "assumption: knee to ankle")
ANKLE_HEIGHT = _q("ankle_height", 0.04, "m", "assumption: ankle axis above the sole")
FOOT_SIZE = _q("foot_size", (0.18, 0.13), "m", "app. E.1.4", "sole length x width")
HEEL_TO_ANKLE = _q("heel_to_ankle", 0.05, "m", "ch. 4 §IV-B (ZMP bounds -0.05..0.13)",
                   "ankle 0.05 m from the heel, 0.13 m from the toe")
SOLE_THICKNESS = _q("sole_thickness", 0.01, "m", "assumption: the thesis' sole is a cap of a "
                    "10 m sphere, flat to 0.4 mm over the foot; a flat box is used instead")
KNEE_CAP_RADIUS = _q("knee_cap_radius", 0.025, "m", "assumption: ch. 2.1.2 gives spheres at "
                     "the top of the lower legs, radius not given")
KNEE_CAP_OFFSET_X = _q("knee_cap_offset_x", 0.01, "m", "assumption: kneecap sphere centre in "
                       "front of the knee axis, so the knees touch first when kneeling")
ARM_UPPER_LENGTH = _q("arm_upper_length", 0.12, "m", "assumption: shoulder to elbow")
ARM_LOWER_LENGTH = _q("arm_lower_length", 0.12, "m", "assumption: elbow to tip")
ELBOW_ANGLE = _q("elbow_angle", 20 * DEG, "rad", "assumption: fixed elbow (ch. 2.1.2), "
                 "forearm bent 20 deg forwards")
ARM_TIP_RADIUS = _q("arm_tip_radius", 0.01, "m", "assumption: the thesis' arm tips are "
                    "contact points; MuJoCo needs a small sphere")

# --------------------------------------------------------------------------------------
# Joint ranges and end-stops (§2.1.4, app. A lost, app. E.3)
# --------------------------------------------------------------------------------------
JOINT_RANGE = _q(
    "joint_range",
    {**_per_joint({"ankle_y": (-70 * DEG, 45 * DEG), "knee": (-2 * DEG, 155 * DEG),
                   "hip_y": (-160 * DEG, 45 * DEG), "hip_x": (-25 * DEG, 35 * DEG),
                   "hip_z": (-30 * DEG, 30 * DEG), "shoulder": None}),
     "left_ankle_x": (-30 * DEG, 30 * DEG), "right_ankle_x": (-30 * DEG, 30 * DEG)},
    "rad",
    "assumption: app. A (lost); human-like, wide enough for the get-up postures of ch. 3 "
    "(ankle_y -60, knee 150, hip_y -150 deg) with 5-10 deg to spare; shoulders unlimited "
    "(get-up targets reach 360 deg, app. E.6)",
    "None = unlimited (no end-stop)",
)
ABSOLUTE_SHOULDER_RANGE = _q("absolute_shoulder_range", (-90 * DEG, 390 * DEG), "rad",
                             "assumption: the shoulders are unlimited; policies without a "
                             "baseline map action -1..1 onto this span, which covers the "
                             "get-up targets 10..360 deg (app. E.6) with 90 deg and 30 deg to spare")
ENDSTOP_SOLREF = _q("endstop_solref", (0.01, 1.0), "(s, -)",
                    "assumption: eq. 2.12 Hunt-Crossley end-stop; MuJoCo's soft limit as a "
                    "critically damped (ratio 1) spring of 10 ms time constant, i.e. stiffness "
                    "I/tau^2 for the joint's inertia I; like eq. 2.4 it never pulls")

# --------------------------------------------------------------------------------------
# Springs and dampers on the joints (§2.1.1, ch. 4 table I)
# --------------------------------------------------------------------------------------
ANKLE_SPRING = _q("ankle_spring", 58.0, "Nm/rad", "ch. 4 table I (K)",
                  "torsional spring on the passive ankle_x joints")
ANKLE_SPRING_REST = _q("ankle_spring_rest", -7 * DEG, "rad", "ch. 4 table I (phi_N0)",
                       "same angle both sides (mirrored axes): shank tilted 7 deg inwards")
ANKLE_X_DAMPING = _q("ankle_x_damping", 0.5, "Nm s/rad", "assumption: §2.1.1 has dampers on "
                     "all joints, values not given; about 5 % of critical for the spring "
                     "with the robot's 11.6 kg at 0.48 m")
DRIVEN_DAMPING = _q("driven_damping", 0.05, "Nm s/rad", "assumption: §2.1.1 linear joint "
                    "friction, value not given; small gearbox viscous friction")

# --------------------------------------------------------------------------------------
# Motors and gears (§2.2, app. B)
# --------------------------------------------------------------------------------------
MOTOR_CONT_TORQUE = _q("motor_cont_torque", {"RE30": 0.0850, "RE25": 0.0267}, "Nm",
                       "app. B: RE30 60 W 24 V winding (310007) 85.0 mNm; RE25 20 W 24 V "
                       "winding (302005) 26.7 mNm (max continuous torque)")
MOTOR_ROTOR_INERTIA = _q("motor_rotor_inertia", {"RE30": 33.3e-7, "RE25": 10.7e-7}, "kg m^2",
                         "app. B: rotor inertia 33.3 g cm^2 (RE30), 10.7 g cm^2 (RE25)")
JOINT_MOTOR = _q(
    "joint_motor",
    _per_joint({"ankle_y": "RE30", "knee": "RE30", "hip_y": "RE30", "hip_x": "RE30",
                "hip_z": "RE25", "shoulder": "RE25"}),
    "-",
    "assumption: app. A (lost); the big RE30 on the sagittal leg joints and hip roll, which "
    "carry the body, the RE25 on hip yaw and the shoulder (ch. 3: shoulder weakest)",
)
GEAR_RATIO = _q(
    "gear_ratio",
    _per_joint({"ankle_y": 66.0, "knee": 66.0, "hip_y": 66.0, "hip_x": 66.0, "hip_z": 71.0,
                "shoulder": 43.0}),
    "-",
    "assumption: app. A (lost); maxon planetary ratios: 66:1 on the 32 mm gearhead "
    "(5.6 Nm out, under its 6 Nm rating), 71:1 and 43:1 on the 26 mm one (under 2 Nm)",
)
TORQUE_LIMIT = _q(
    "torque_limit",
    {j: MOTOR_CONT_TORQUE.value[JOINT_MOTOR.value[j]] * GEAR_RATIO.value[j]
     for j in DRIVEN_JOINTS},
    "Nm",
    "§2.2: max continuous motor torque x gear ratio (derived from the rows above)",
    "ankle_y/knee/hip_y/hip_x 5.61, hip_z 1.90, shoulder 1.15: the shoulder is the weakest",
)
ARMATURE = _q(
    "armature",
    {j: MOTOR_ROTOR_INERTIA.value[JOINT_MOTOR.value[j]] * GEAR_RATIO.value[j] ** 2
     for j in DRIVEN_JOINTS},
    "kg m^2",
    "derived: rotor inertia x ratio^2 (reflected motor inertia). The thesis models ideal "
    "torque sources (§2.2.1) and asks for the motor inertia later; it is kept because it "
    "is real and steadies the servo at the physics rate",
)

# ---- Thermal motor model (optional, ``motor_model="thermal"``; §2.2, app. B) ----
_RE25_CATALOGUE = ("maxon catalogue RE 25 20 W (the app. B sheet; its thermal lines 17-22 are garbled "
                   "in the thesis text, whose surviving fragments '2.4 s', '910 s' agree)")
MOTOR_STALL_TORQUE = _q("motor_stall_torque", {"RE30": 1.020, "RE25": 0.257}, "Nm",
                        "app. B: stall torque, RE30 24 V (310007) 1020 mNm, RE25 24 V (302005) 257 mNm")
MOTOR_RESISTANCE = _q("motor_resistance", {"RE30": 0.611, "RE25": 2.19}, "ohm",
                      "app. B: terminal resistance of the same windings",
                      "taken constant (its rise with the winding temperature, +0.39 %/K for copper, "
                      "is left out: the model is P = R I^2 as in the thermal data's definition)")
MOTOR_TORQUE_CONSTANT = _q("motor_torque_constant", {"RE30": 0.0259, "RE25": 0.0234}, "Nm/A",
                           "app. B: torque constant 25.9 mNm/A (RE30), 23.4 mNm/A (RE25)")
MOTOR_THERMAL_RESISTANCE = _q("motor_thermal_resistance", {"RE30": (6.0, 1.7), "RE25": (3.1, 14.0)},
                              "K/W", "app. B (RE30 lines 17-18); RE25: " + _RE25_CATALOGUE,
                              "(winding-housing R_th1, housing-ambient R_th2)")
MOTOR_THERMAL_TIME_CONSTANT = _q("motor_thermal_time_constant", {"RE30": (16.2, 714.0),
                                                                 "RE25": (12.4, 910.0)}, "s",
                                 "app. B (RE30 lines 19-20; RE25 motor 910 s); RE25 winding: "
                                 + _RE25_CATALOGUE, "(winding tau_w, motor tau_m)")
MOTOR_MAX_WINDING_TEMP = _q("motor_max_winding_temp", 125.0, "degC",
                            "app. B: max. permissible winding temperature +125 C (RE30 line 22; "
                            "RE25 graphite-brush catalogue value)")
AMBIENT_TEMP = _q("ambient_temp", 25.0, "degC", "assumption: app. B rates the continuous torque "
                  "'during continuous operation at 25 C ambient' (the sheets' note); a room-"
                  "temperature lab", "every episode starts with the motors at ambient (cold)")
GEARHEAD_CONT_TORQUE = _q(
    "gearhead_cont_torque",
    _per_joint({"ankle_y": 6.0, "knee": 6.0, "hip_y": 6.0, "hip_x": 6.0, "hip_z": 2.0,
                "shoulder": 2.0}),
    "Nm",
    "app. B: max continuous output torque of the planetary gearheads, 32 mm '0.75 - 6.0 Nm' "
    "(on the RE30 joints) and 26 mm '0.5 - 2.0 Nm' (on the RE25 joints, see gear_ratio)",
)
GEARHEAD_INTERMITTENT_FACTOR = _q("gearhead_intermittent_factor", 1.25, "-",
                                  "assumption: app. B prints only the continuous ratings; maxon "
                                  "rates its planetary gearheads' intermittent output torque at "
                                  "about 1.25 x the continuous one (GP 32 C: 6.0 -> 7.5 Nm)")
PEAK_TORQUE_LIMIT = _q(
    "peak_torque_limit",
    {j: min(MOTOR_STALL_TORQUE.value[JOINT_MOTOR.value[j]] * GEAR_RATIO.value[j],
            GEARHEAD_INTERMITTENT_FACTOR.value * GEARHEAD_CONT_TORQUE.value[j])
     for j in DRIVEN_JOINTS},
    "Nm",
    "§2.2 ('the stall torque of a motor can be sustained shortly'): stall torque x gear ratio "
    "(ideal gear, as torque_limit), clipped at the gearhead's intermittent rating (derived)",
    "the thermal motor model's limit while the winding stays cool: 7.5 Nm on the RE30 joints, "
    "2.5 Nm on hip_z and shoulder (all gearhead-bound)",
)

# --------------------------------------------------------------------------------------
# PID (eq. 2.13, app. E.4)
# --------------------------------------------------------------------------------------
STAND_GAINS = _q(
    "stand_gains",
    _per_joint({"ankle_y": (40.0, 10.0, 1.0), "knee": (40.0, 10.0, 1.0),
                "hip_y": (40.0, 10.0, 1.0), "hip_x": (40.0, 10.0, 1.0),
                "hip_z": (10.0, 2.0, 0.3), "shoulder": (4.0, 0.5, 0.1)}),
    "(Nm/rad, Nm/(rad s), Nm s/rad)",
    "assumption: (kp, ki, kv) for holding a posture; the thesis sets gains per task and "
    "state (§2.2.2), values not printed. ki > 0 in the MJCF gives every servo its integral "
    "state, so controllers can change ki at run time",
    "the get-up and gait controllers write their own gains at run time",
)
PID_IMAX = _q("pid_imax", 0.5, "rad s", "assumption: anti-windup bound of the integral state "
              "(E.4 has none); at ki = 10 it is a 5 Nm contribution, near the torque limit")
PID_TAMENESS = _q("pid_tameness", 0.1, "-", "assumption: beta of eq. 2.13 for the reference "
                  "PID (20-sim's default tameness); MuJoCo's native PID has no filter")

# --------------------------------------------------------------------------------------
# Ground contact and friction (§2.1.2-2.1.3, app. E.2)
# --------------------------------------------------------------------------------------
CONTACT_PENETRATION = _q("contact_penetration", 0.001, "m",
                         "assumption: eps_ss of eq. 2.3, admissible steady penetration")
CONTACT_SOLREF = _q(
    "contact_solref",
    (math.sqrt(CONTACT_PENETRATION.value / GRAVITY.value), 1.0),
    "(s, -)",
    "eq. 2.3 with the D typo fixed (D = 2 sqrt(K M), critical damping): K = M g / eps_ss "
    "gives a natural frequency sqrt(g / eps_ss) whatever M, hence MuJoCo's solref time "
    "constant sqrt(eps_ss / g) = 10.1 ms and damping ratio 1",
    "MuJoCo's soft contact, like Hunt-Crossley eq. 2.4, only pushes",
)
FRICTION = _q("friction", (0.5, 0.02, 0.0), "(-, m, m)",
              "app. E.2: translational mu_st 0.5, rotational about z mu_c 0.02; rolling zero "
              "(§2.1.2 'rolling friction assumed zero')",
              "MuJoCo's Coulomb cone takes one coefficient per direction: the static value "
              "for sliding, the Coulomb value for torsion; no Stribeck or viscous term")
TOUCH_SITE_MARGIN = _q("touch_site_margin", (0.002, 0.004), "m",
                       "assumption: MuJoCo's touch sensor sums the contacts whose point lies "
                       "inside its site's box; the sole's box grown by 2 mm around its outline "
                       "(contacts at the sole's edges) and 4 mm below and above (a contact point "
                       "lies at half the penetration, eps_ss = 1 mm at rest, more on impact)",
                       "(around the outline, below and above): added to the sole's half sizes "
                       "(length, width; thickness) for the left_sole_touch and right_sole_touch sites")

# --------------------------------------------------------------------------------------
# Simulation (assumption; justified in docs/environments.md)
# --------------------------------------------------------------------------------------
TIMESTEP = _q("timestep", 0.002, "s", "assumption: 5x below the contact time constant "
              "(10.1 ms) as MuJoCo advises (>= 2x), 20-sim used a variable step")
FALL_HEIGHT = _q("fall_height", 0.30, "m", "assumption: torso COM below half its standing "
                 "height (0.62 m) counts as a fall for the upright tasks")
FALL_TILT = _q("fall_tilt", 60 * DEG, "rad", "assumption: torso axis tilted more than this "
               "from vertical counts as a fall for the upright tasks")
STAND_POSE = _q(
    "stand_pose",
    {**{j: 0.0 for j in JOINT_NAMES},
     **{f"{s}_hip_x": -ANKLE_SPRING_REST.value for s in SIDES},
     **{f"{s}_ankle_x": ANKLE_SPRING_REST.value for s in SIDES}},
    "rad",
    "derived: straight legs abducted by -phi_N0 = 7 deg, so the passive ankles rest at their "
    "spring's rest angle with both soles flat (the compass walker's splayed stance, ch. 4); "
    "with hip_x = 0 the springs roll the feet onto their outer edges",
    "standing pose of TulipStand/TulipWalk; all other joints 0 (arms down)",
)
CONTROL_DT = _q("control_dt", 0.02, "s", "assumption: 50 Hz policy/setpoint rate; the PID "
                "itself runs natively at every physics step")
STAND_EPISODE_TIME = _q("stand_episode_time", 10.0, "s", "assumption (task): TulipStand-v0 "
                        "episodes last 10 s (500 control steps at 50 Hz)")

# ---- Getting up (ch. 3, app. D, E.6, F) ----
GETUP_PRONE_POSE = _q(
    "getup_prone_pose",
    {"ankle_y": 30 * DEG, "knee": 20 * DEG, "hip_y": 0.0, "hip_x": 0.0, "hip_z": 0.0,
     "shoulder": 5 * DEG},
    "rad",
    "assumption: ch. 3 starts 'prone, face-down' without angles; toes pointed and knees "
    "slightly bent so the robot rests on torso, knee caps and arm tips with the soles clear",
    "root pitched +90 deg about y (torso front down, head forward); passive ankles at 0",
)
GETUP_POSTURES = _q(
    "getup_postures",
    (
        {"ankle_y": -60 * DEG, "knee": 45 * DEG, "hip_y": 0.0, "hip_x": 0.0, "hip_z": 0.0, "shoulder": 10 * DEG},
        {"ankle_y": -60 * DEG, "knee": 45 * DEG, "hip_y": 0.0, "hip_x": 0.0, "hip_z": 0.0, "shoulder": 180 * DEG},
        {"ankle_y": -68 * DEG, "knee": 87 * DEG, "hip_y": -139 * DEG, "hip_x": 0.0, "hip_z": 0.0, "shoulder": 244 * DEG},
        {"ankle_y": -55 * DEG, "knee": 39 * DEG, "hip_y": -148 * DEG, "hip_x": 0.0, "hip_z": 0.0, "shoulder": 302 * DEG},
        {"ankle_y": -68 * DEG, "knee": 153 * DEG, "hip_y": -158 * DEG, "hip_x": 0.0, "hip_z": 0.0, "shoulder": 379 * DEG},
        {"ankle_y": -68 * DEG, "knee": 153 * DEG, "hip_y": -154 * DEG, "hip_x": 0.0, "hip_z": 0.0, "shoulder": 268 * DEG},
        {"ankle_y": 0.0, "knee": 0.0, "hip_y": 0.0, "hip_x": 0.0, "hip_z": 0.0, "shoulder": 360 * DEG},
    ),
    "rad",
    "states 0-1 (i, ii) and 6 (vii) as app. E.6 / table 3.2; states 2-5 ADAPTED (see "
    "docs/getup.md): the thesis' iii (-60, 70, -20, 200) and iv (-60, 150, -150, 260) stall "
    "or somersault the robot over its head in this model (the 1.15 Nm shoulders cannot hold "
    "the chest); found with a cross-entropy search over angles and durations, rounded and "
    "kept 2 deg inside the joint ranges",
    "thesis states 5-6 (lean, lift a leg) start a gait and are left out: the task ends standing",
)
GETUP_EPSILON = _q("getup_epsilon", 0.03, "rad", "app. E.6 (epsilon = 0.03, compared in deg)",
                   "transition when sum |posture - q| over the 12 driven joints < epsilon")
GETUP_DURATION = _q("getup_duration", 2.0, "s", "app. F (deltaT = 2)",
                    "duration of every move between postures")
GETUP_FIRST_DURATION = _q("getup_first_duration", 2.0, "s", "assumption: app. F starts with a "
                          "4 s move after 1 s; 2 s like the other moves keeps the 20 s budget")
GETUP_ZETA = _q("getup_zeta", 0.7, "-", "§3.2 (damping ratio 0.7 for all joints)")
GETUP_JOINT_INERTIA = _q(
    "getup_joint_inertia",
    {"ankle_y": 0.5, "knee": 0.3, "hip_y": 0.3, "hip_x": 0.3, "hip_z": 0.05, "shoulder": 0.02},
    "kg m^2",
    "assumption: inertia each joint moves while the robot's weight rests on the limbs (ankle: "
    "the whole robot about the ankle, knee/hip: the upper body), rounded; the bare distal-link "
    "inertias of the model (0.017, 0.055, 0.27, 0.27, 0.010, 0.0076) gave gains so soft that "
    "the squat sagged onto the knee end-stop",
)
GETUP_INTEGRAL_RATIO = _q("getup_integral_ratio", 0.1, "-", "assumption: ki = r w kp; the "
                          "thesis' PID has an I part (E.4) but no values; a slow integral "
                          "removes the gravity offset so the epsilon criterion can be met")
GETUP_BANDWIDTH = _q(
    "getup_bandwidth",
    tuple({"ankle_y": 15.0, "knee": 15.0, "hip_y": 15.0, "hip_x": 15.0, "hip_z": 15.0,
           "shoulder": 15.0} for _ in range(7)),
    "rad/s",
    "assumption: §3.2 asks for 'a low bandwidth', value not printed; closed-loop natural "
    "frequency (2.4 Hz) per state and joint kind",
)
GETUP_STATE_DURATION = _q("getup_state_duration", (2.0, 2.0, 1.4, 1.45, 2.3, 2.5, 3.5), "s",
                          "adaptation: app. F moves every joint in deltaT = 2 s; here the "
                          "move into each state has its own duration (found with the postures)",
                          "the tuck-and-rock (states 2-5) is dynamic: with (2, 2, 2, 2, 3, 3, 4) s "
                          "it stands in 4 of 10 seeds; 2 s for the squat-to-stand made the knees "
                          "saturate")
GETUP_IMPULSE_STATE = _q("getup_impulse_state", 4, "-", "§3.1-3.2: the shoulders give an "
                         "impulse between postures iv and vi; here on leaving the tuck (state 4) "
                         "for the rock back onto the feet (state 5)")
GETUP_IMPULSE_DURATION = _q("getup_impulse_duration", 0.3, "s", "assumption: the shoulders' "
                            "move on that transition is this short, so their servos saturate")
GETUP_TIMEOUT = _q("getup_timeout", 0.0, "s", "adaptation: app. F has no time-out; here a "
                   "state also ends this long after its profile ended",
                   "with arms on the floor and knees against end-stops the summed error never "
                   "falls below epsilon = 0.03 rad, so the routine would stall in posture iii")
# the sensing routine of TulipGetUp-v1 (issue 15): the same thesis postures i, ii and vii and
# jerk-sine profiles, states 2-5 and the durations searched again with every state ending on
# what the robot senses (params below); TulipGetUp-v0 keeps the rows above
_SENSING_TUNED = ("adaptation: python eval/tune_getup.py (an evolution strategy over states 2-5's angles "
                  "and the durations, every state guarded), first scored on success over nominal, torso and "
                  "whole-body mass +-15 % and floor friction 0.5x / 1.25x, then (--randomized) on 12 draws "
                  "of TulipGetUp-v1's training randomization from prone and face up, where it stood in 21 "
                  "of 24 (the first values in 17); rounded to 1 deg / 0.01 s")
GETUP_SENSING_POSTURES = _q(
    "getup_sensing_postures",
    (
        GETUP_POSTURES.value[0],
        GETUP_POSTURES.value[1],
        {"ankle_y": -68 * DEG, "knee": 81 * DEG, "hip_y": -140 * DEG, "hip_x": 0.0, "hip_z": 0.0, "shoulder": 260 * DEG},
        {"ankle_y": -62 * DEG, "knee": 60 * DEG, "hip_y": -150 * DEG, "hip_x": 0.0, "hip_z": 0.0, "shoulder": 308 * DEG},
        {"ankle_y": -68 * DEG, "knee": 152 * DEG, "hip_y": -155 * DEG, "hip_x": 0.0, "hip_z": 0.0, "shoulder": 360 * DEG},
        {"ankle_y": -66 * DEG, "knee": 150 * DEG, "hip_y": -158 * DEG, "hip_x": 0.0, "hip_z": 0.0, "shoulder": 244 * DEG},
        GETUP_POSTURES.value[6],
    ),
    "rad", _SENSING_TUNED,
    "states 0, 1 and 6 are getup_postures' (thesis i, ii, vii); the v0 states 2-5 under the "
    "guards below stand in 3 of the 7 search cases (nominal, friction 0.5x and 1.25x)",
)
GETUP_SENSING_DURATION = _q("getup_sensing_duration", (2.0, 2.0, 0.79, 1.12, 0.74, 2.25, 3.38), "s", _SENSING_TUNED,
                            "the moves into states 0 and 1 are getup_state_duration's")
GETUP_SENSING_IMPULSE_DURATION = _q("getup_sensing_impulse_duration", 0.25, "s", _SENSING_TUNED)
GETUP_GUARDS = _q(
    "getup_guards",
    (
        {"tolerance": 0.3, "timeout": 1.0},
        {"tolerance": 0.3, "timeout": 1.0},
        {"up_range": (-1.0, -0.8), "feet_loaded": True, "max_rate": 0.5, "timeout": 1.0},
        {"up_range": (-1.0, -0.7), "feet_loaded": True, "max_rate": 0.5, "timeout": 1.0},
        {"up_range": (0.25, 1.0), "max_com_offset": 0.08, "timeout": 1.0, "retry": 2},
        {"up_range": (0.2, 1.0), "feet_loaded": True, "max_com_offset": 0.06, "max_rate": 0.3, "timeout": 1.0,
         "retry": 3},
        {"up_range": (-1.0, 0.5), "max_rate": 0.3, "timeout": float("inf")},
    ),
    "rad, -, m, rad/s, s",
    "assumption (issue 15: states end on what the robot senses, time-outs only as a fallback): "
    "read off the nominal run of the v0 routine (docs/getup.md): the free moves 0-1 reach their "
    "posture within 0.05 rad (tolerance 0.3 rad summed); the pike (2) and the wind-up (3) "
    "stand inverted on the feet (torso up-axis z -0.97 / -0.85) and settle (< 0.1 rad/s); the "
    "roll (4) is over when the torso has come up (z 0.34) with the COM 3 cm from the soles' "
    "midpoint; the squat (5) holds z 0.38, COM 3 cm, both soles loaded; the stand (6) ends only "
    "when the robot has fallen (torso more than 60 deg from vertical, at rest; no time-out): the "
    "routine then starts over (settle)",
    "per state: summed posture error [rad], torso up-axis z range, both soles loaded, COM to "
    "soles' midpoint [m], torso angular speed [rad/s], fallback time-out after the profile [s], "
    "state to go back to on the time-out (a stalled tuck-roll (4) goes back to the pike (2) and "
    "winds up from a settled stance: from prone 18/20 held-out seeds stand on the robot 15 % "
    "heavier and 20/20 at friction 1.25x, against 15/20 and 7/20 when it winds up again from "
    "where it stalled (3), python eval/getup_v1_targets.py --starts prone --cases "
    "robot_mass_1.15 floor_friction_1.25; a stalled squat (5) winds up again)",
)
GETUP_SETTLE = _q(
    "getup_settle",
    {"duration": 0.5, "max_rate": 0.2, "timeout": 3.0, "face_down_below": -0.7},
    "s, rad/s, s, -",
    "assumption: TulipGetUp-v1's first state holds the start pose (0.5 s move) until the torso "
    "turns slower than 0.2 rad/s (a side or random start has fallen and come to rest; the v0 "
    "routine's states rest below 0.1 rad/s), at most 3 s after its move; face down = the "
    "torso's front axis within 45 deg of straight down (a robot left on its side after a roll, "
    "front axis -0.4, has a leg pinned under it and cannot reach the thesis' first posture)",
    "then the routine starts the thesis' postures when face down, else rolls (again)",
)
_ROLL_TUNED = ("adaptation (the thesis gets up from prone only): an evolution strategy over the three "
               "postures (every joint, each side) and durations, scored on the torso's front axis 5 s "
               "after a face-up start (-1 = face down) over nominal, torso mass 1.15x, body mass "
               "0.85x and friction 0.5x (docs/getup.md), rounded to 1 deg / 0.01 s")
GETUP_ROLL_POSTURES = _q(
    "getup_roll_postures",
    (
        {"left_ankle_y": 32 * DEG, "left_knee": 49 * DEG, "left_hip_y": -72 * DEG, "left_hip_x": -4 * DEG,
         "left_hip_z": -3 * DEG, "left_shoulder": 54 * DEG, "right_ankle_y": -68 * DEG, "right_knee": 30 * DEG,
         "right_hip_y": -5 * DEG, "right_hip_x": 28 * DEG, "right_hip_z": 6 * DEG, "right_shoulder": 385 * DEG},
        {"left_ankle_y": 43 * DEG, "left_knee": 106 * DEG, "left_hip_y": -29 * DEG, "left_hip_x": 27 * DEG,
         "left_hip_z": 12 * DEG, "left_shoulder": 296 * DEG, "right_ankle_y": -28 * DEG, "right_knee": 42 * DEG,
         "right_hip_y": -94 * DEG, "right_hip_x": 1 * DEG, "right_hip_z": 15 * DEG, "right_shoulder": 45 * DEG},
        {"left_ankle_y": 10 * DEG, "left_knee": 0 * DEG, "left_hip_y": -116 * DEG, "left_hip_x": 19 * DEG,
         "left_hip_z": -23 * DEG, "left_shoulder": 243 * DEG, "right_ankle_y": -58 * DEG, "right_knee": 36 * DEG,
         "right_hip_y": -13 * DEG, "right_hip_x": 3 * DEG, "right_hip_z": 6 * DEG, "right_shoulder": 148 * DEG},
    ),
    "rad", _ROLL_TUNED,
    "face up to face down over the right side: the left arm pushes into the floor behind, the "
    "right leg swings up and across, the left leg follows (asymmetric: per joint name)",
)
_ROLL_MARGIN = ("adaptation: the roll alone under TulipGetUp-v1's training randomization, the seeds "
                "face down within 8 s from supine and both sides (tulip_gym.getup_tuning.score_roll): "
                "the ES values (last swing 1.45 s, the get-up's 15 rad/s) 101/120 on seeds 2000-2039 "
                "and 99/120 on 3000-3039; a last swing of 1.8 s with 20 rad/s 119/120 and 117/120 "
                "(1.6-2.0 s and 20-30 rad/s tried: the longer last swing holds the leg across until "
                "the body has tipped over, where the settle's return to the prone pose rolled it back)")
GETUP_ROLL_DURATION = _q("getup_roll_duration", (0.40, 1.35, 1.80), "s",
                         _ROLL_TUNED + "; the last swing lengthened: " + _ROLL_MARGIN,
                         "all three are swings (each ends with its profile); then the routine "
                         "settles again (getup_settle) and looks whether it lies face down")
GETUP_ROLL_BANDWIDTH = _q("getup_roll_bandwidth", 20.0, "rad/s", _ROLL_MARGIN,
                          "every joint of the three roll swings (the other states: getup_bandwidth)")
GETUP_MAX_RETRIES = _q("getup_max_retries", 3, "-", "assumption: a stalled roll is tried again "
                       "at most 3 times (each try ~3 s of the 20 s episode)")
GETUP_STAND_HEIGHT = _q("getup_stand_height", 0.62, "m", "derived: torso COM height standing "
                        "straight on the floor in the generated model; a test checks it")
GETUP_HEIGHT_FRACTION = _q("getup_height_fraction", 0.9, "-", "assumption (task): standing "
                           "needs the torso at >= 90 % of its standing height")
GETUP_MAX_TILT = _q("getup_max_tilt", 15 * DEG, "rad", "assumption (task): torso axis within "
                    "15 deg of vertical counts as upright")
GETUP_MAX_SOLE_TILT = _q("getup_max_sole_tilt", 10 * DEG, "rad", "assumption (task): a sole "
                         "is flat when its normal is within 10 deg of vertical")
GETUP_MIN_SOLE_FORCE = _q("getup_min_sole_force", 5.0, "N", "assumption (task): a sole is on "
                          "the ground when its touch sensor reads >= 5 N (4 % of the weight)")
GETUP_HOLD_TIME = _q("getup_hold_time", 2.0, "s", "assumption (task): standing must hold 2 s")
GETUP_CONTACT_HOLD = _q("getup_contact_hold", 0.1, "s", "assumption (TulipGetUp-v1's standing test): a sole "
                        "that pressed with getup_min_sole_force within the last 0.1 s (5 control steps) "
                        "counts as on the ground, a debounce of the touch sensor: under the training's "
                        "sensor noise and latency the standing robot's feet chatter (~17 Hz) and a "
                        "sole reads 0 N for single 20 ms samples while the torso stays within 1 deg of "
                        "upright, which broke every 2 s hold (validation seeds 2006 and 2016 from prone "
                        "stood 18 s without a success); TulipGetUp-v0 keeps 0 (this sample only)")
GETUP_EPISODE_TIME = _q("getup_episode_time", 20.0, "s", "assumption (task): get up within "
                        "20 s simulated (thesis table 3.1: 12 s)")


# ---- Walking (ch. 4) ----
WALK_TABLE_MASS = _q("walk_table_mass", 11.5, "kg", "ch. 4 table I (m_w)",
                     "the compass walker's mass in table I; the robot's is total_mass (11.6 kg)")
GAIT_TABLE_SPEED = _q("gait_table_speed", 0.694, "m/s", "ch. 4 table I (2.5 km/h; §IV-B "
                      "prints 0.68 m/s)")
GAIT_TABLE_STEP_TIME = _q("gait_table_step_time", 0.5, "s", "ch. 4 table I (t_step)")
GAIT_SPLAY = _q("gait_splay", 10 * DEG, "rad", "ch. 4 table I (phi_s)",
                "leg splay of the compass-walker design, eq. 11")
GAIT_TABLE_MOMENT = _q("gait_table_moment", (1.115, -13.95), "N m", "ch. 4 §IV-B (eq. 14: a, b)")
GAIT_TABLE_DY = _q("gait_table_dy", 0.06, "m", "ch. 4 table I (dy: swing foot at com_y + dy)")
_WALK_TUNED = ("assumption: tuned in simulation (python eval/tune_walk.py: an evolution strategy "
               "over the gait controller's parameters on the vector env, docs/walking.md); the thesis "
               "never ran its gait (ch. 5)")
WALK_SPEED = _q("walk_speed", 0.42, "m/s", "assumption: TulipWalk-v0's default command; the "
                "controller walks it on all seeds (docs/walking.md), the thesis' 0.694 m/s not")
WALK_STEP_TIME = _q("walk_step_time", 0.2312, "s", _WALK_TUNED, "table I has 0.5 s")
WALK_HEIGHT = _q("walk_height", 0.4287, "m", _WALK_TUNED, "hip above ankle while walking "
                 "(0.44 m straight): knees slightly bent")
WALK_CLEARANCE = _q("walk_clearance", 0.03747, "m", _WALK_TUNED, "swing foot lift")
WALK_DY = _q("walk_dy", 0.1166, "m", _WALK_TUNED, "lateral placement of the swing ankle from "
             "the pelvis (thesis' com_y + dy rule; table I has dy = 0.06 m from the COM)")
WALK_K_Y = _q("walk_k_y", 0.09743, "-", _WALK_TUNED, "fraction of the lateral capture-point "
              "offset v_y / omega added to the placement")
WALK_ATTITUDE_GAIN = _q("walk_attitude_gain", (-0.4673, -0.4573), "-", _WALK_TUNED,
                        "(roll, pitch): the stance leg is solved for the torso at "
                        "-gain x measured attitude; 0 = drive it back to upright exactly, "
                        "< 0 = over-correct (more torso feedback)")
WALK_SWAY = _q("walk_sway", -0.5359, "-", _WALK_TUNED, "stance ankle's lateral offset scales by "
               "(1 - sway x phase): hip roll steering the body over the passive ankle")
WALK_PITCH_REF = _q("walk_pitch_ref", 0.1106, "rad", _WALK_TUNED, "forward torso lean")
WALK_SWING_BLEND = _q("walk_swing_blend", 0.3681, "-", _WALK_TUNED, "fraction of the step in "
                      "which the swing foot reaches its horizontal target")
WALK_SWING_DELAY = _q("walk_swing_delay", 0.01953, "-", _WALK_TUNED, "fraction of the step after a touchdown "
                      "in which the swing foot stays where it was (double support)")
WALK_GAINS = _q("walk_gains", (103.8, 7.29), "(Nm/rad, Nm s/rad)", _WALK_TUNED,
                "(kp, kv) of the leg servos while walking; ki = 0; shoulders keep stand_gains")
WALK_START_WIDTH = _q("walk_start_width", 0.0984, "m", _WALK_TUNED, "ankle offset from the "
                      "pelvis centre in the start pose (double support)")
WALK_START_TIME = _q("walk_start_time", 0.3, "s", "assumption: settle in double support "
                     "before the first step")
WALK_SWING_WINDOW = _q("walk_swing_window", (0.9363, 1.2), "-", _WALK_TUNED + " (min); "
                       "assumption (max)", "a touchdown ends the step after min x step_time; "
                       "the step ends at max x step_time at the latest")
WALK_TOUCH_FORCE = _q("walk_touch_force", 5.0, "N", "assumption: foot on the ground when its "
                      "touch sensor reads >= 5 N (4 % of the weight)")
WALK_VEL_FILTER = _q("walk_vel_filter", 0.2085, "-", _WALK_TUNED, "first-order low-pass factor "
                     "per control step on the velocimeter (time constant ~ 80 ms)")
WALK_EPISODE_TIME = _q("walk_episode_time", 20.0, "s", "assumption (task): TulipWalk-v0 "
                       "episodes last 20 s (1000 control steps)")
WALK_IK_WORKSPACE = _q("walk_ik_workspace", (0.99, 0.05), "(-, m)", "assumption: (reach "
                       "fraction, min depth) of the gait controller's ankle targets",
                       "targets beyond 0.99 of the straight leg are pulled in (a straight knee is "
                       "singular), targets less than 5 cm below the hip (a torso knocked far "
                       "over) lowered: control/ik.py clamp_to_workspace")
WALK_COMMAND_RANGE = _q("walk_command_range", ((-0.2, 0.8), (-0.15, 0.15), (-0.6, 0.6)), "(m/s, m/s, rad/s)",
                        "assumption: the commands (vx, vy, yaw_rate) the gait controller accepts",
                        "covers issue 13's targets (forward 0.1-0.45 m/s continuous, the thesis' 0.694 "
                        "with the thermal motor model, lateral +-0.1, yaw +-0.5) with room for random commands")
WALK_COM_HEIGHT = _q("walk_com_height", 0.41, "m", "model: the robot's COM above the floor in the start pose "
                     "(0.410 m, MuJoCo subtree COM)", "z_c of the LIPM, omega = sqrt(g / z_c) (control/planner.py)")
WALK_ZMP_NOMINAL = _q("walk_zmp_nominal", -0.01023, "m", _WALK_TUNED, "the ZMP reference: ahead of the stance "
                      "ankle, constant over a step (control/planner.py)")
WALK_ZMP_BOUNDS = _q("walk_zmp_bounds", (-0.035, 0.035), "m", "assumption: the feasible ZMP reference, "
                     "relative to the stance ankle", "inside the foot (heel -0.05, toe +0.13) and within the ankle "
                     "pitch motor's continuous torque at the robot's weight (5.61 N m / (11.6 kg g) = 0.049 m), "
                     "with 14 mm kept for the tracking error")
WALK_K_X = _q("walk_k_x", 0.12, "s", _WALK_TUNED, "Raibert gain: the swing foot lands k_x (v - v_cmd) "
               "further ahead (the capture point's velocity term, 1 / omega = 0.20 s, scaled)")
WALK_K_I = _q("walk_k_i", 0.03497, "-", _WALK_TUNED, "speed integral: the propulsion's speed grows by k_i "
              "(v_cmd - v) at every touchdown")
WALK_K_V = _q("walk_k_v", 0.0, "-", "assumption: off; added after the search that set the other rows, "
              "0.5 by hand kept 0/10 frontal pushes and cut the speed at 0.45 m/s (docs/walk_targets.md)",
              "share of the velocity error at a touchdown kept in the step's propulsion (a push is "
              "not braked by the stance servos)")
WALK_SPEED_INT_MAX = _q("walk_speed_int_max", 0.3, "m/s", "assumption: bound of the speed integral "
                        "(anti-windup)")
WALK_K_VY = _q("walk_k_vy", 1.8, "-", "assumption: set by hand (1.5 gave 0.086 / -0.078 m/s lateral speed "
               "for +-0.1 m/s commands with an earlier tuning)", "a lateral command vy moves the stance ankle "
               "sideways relative to the pelvis at k_vy vy (the servos track about half of it)")
WALK_YAW_LEAD = _q("walk_yaw_lead", 0.5, "-", "assumption: the swing foot lands turned yaw_lead yaw_rate T "
                   "ahead of the heading (0.5: symmetric about the stance)")
WALK_K_ZMP = _q("walk_k_zmp", 0.3043, "rad/(m s)", _WALK_TUNED, "integral gain of the "
                "stance ankle pitch on the ZMP error zmp_ref - zmp_meas")


def render_markdown() -> str:
    """Render the table as markdown (``docs/parameters.md``)."""

    def fmt(value: Any, unit: str) -> str:
        if isinstance(value, dict):
            return "<br>".join(f"{k}: {fmt(v, unit)}" for k, v in value.items())
        if isinstance(value, (tuple, list)):
            return "(" + ", ".join(fmt(v, unit) for v in value) + ")"
        if value is None:
            return "unlimited"
        if isinstance(value, float):
            if unit == "rad":
                return f"{value:.4g} ({value / DEG:.3g} deg)"
            return f"{value:.4g}"
        return str(value)

    lines = [
        "# Tulip parameters",
        "",
        "Generated from `tulip_gym/robot/params.py` by `python -m tulip_gym.robot.params`; "
        "do not edit by hand.",
        "",
        "| name | value | unit | source | note |",
        "|---|---|---|---|---|",
    ]
    for q in TABLE.values():
        lines.append(f"| `{q.name}` | {fmt(q.value, q.unit)} | {q.unit} | {q.source} | {q.note} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(render_markdown(), end="")
