#!/usr/bin/env python3
"""Builds the offline FR3 MJCF that franka-sim loads through $FR3_MJCF, from the FR3 URDF.

    fr3_mjcf.py URDF OUT.xml

franka-sim fetches the MuJoCo Menagerie FR3 (meshes, calibrated friction) from GitHub on first
use; this script writes a stand-in from Franka's URDF (Apache-2.0; kinematics, limits, inertias,
no meshes) with MuJoCo's own URDF importer, then makes it fit what franka-sim reads:

* names: franka-sim derives its prefix from the joint ending in ``joint1`` and then looks up
  ``<prefix>joint1..7`` and the body ``<prefix>link7``, so every link and joint is prefixed
  ``fr3_`` (the prefix of the Menagerie ``franka_fr3`` model); static links are kept as bodies
  (``fusestatic`` off) so ``fr3_link0`` / ``fr3_link8`` exist as in the Menagerie;
* the end-effector frame: franka-sim reports ``O_T_EE`` as the pose of ``<prefix>link7``
  composed with ``F_T_EE`` (identity until a client sends SetEE). A real FR3 with the Franka
  Hand configured in Desk reports the hand TCP (flange + 0.1034 m, -45 deg about z), and
  dsreach-franka checks that against its own chain. There is no Desk here, so the body frame of
  ``fr3_link7`` is placed at that TCP: joint 7 is moved by the inverse transform and the
  inertia re-expressed, so the kinematics and dynamics are unchanged (checked below against the
  plain import); ``fr3_link8`` stays at the flange;
* joint armature: the URDF's reflected rotor inertia, gear_ratio^2 * motor_inertia (0.61, 0.61,
  0.46, 0.46, 0.21, 0.21, 0.21 kg m^2). Without it franka-sim's explicit 1 kHz velocity servo
  (200 Nm s/rad on the wrist) is unstable on the light wrist links: measured, joint 7 reached
  -49.5 rad/s within 1 s of a 0.3 rad/s command (0.299 rad/s with the armature);
* geometry: one visual capsule per link (no contact); there are no ``*_collision`` geoms, so
  franka-sim's self-collision reflex is off (it says so in its log). The hand is not modelled
  (run franka-sim with ``--no-gripper``).

Not a Menagerie model: joint friction and damping are the URDF's (0.2 Nm Coulomb, 0.003 Nm s/rad
viscous, not the Menagerie's calibrated values), the hand's mass is absent, and links cannot
collide with each other or the floor.
"""

import sys
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

PREFIX = "fr3_"
#: Flange (link8) offset along link7's z, m, and the Franka Hand TCP beyond it (arm::fr3).
FLANGE_Z = 0.107
HAND_TCP_Z = 0.1034
HAND_ROTATION = -np.pi / 4
CAPSULE_RADIUS = 0.04


def quat_z(angle):
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def quat_mul(a, b):
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, float), np.asarray(b, float))
    return out


def mat(q):
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, float))
    return out.reshape(3, 3)


def armatures(urdf_path):
    """Reflected rotor inertia per joint (kg m^2) from the URDF's <dynamics> attributes."""
    out = {}
    for joint in ET.parse(urdf_path).getroot().iter("joint"):
        dyn = joint.find("dynamics")
        if dyn is not None and "gear_ratio" in dyn.attrib and "motor_inertia" in dyn.attrib:
            out[joint.get("name")] = float(dyn.get("gear_ratio")) ** 2 * float(
                dyn.get("motor_inertia")
            )
    return out


def build(urdf_path):
    spec = mujoco.MjSpec.from_file(urdf_path)
    spec.compiler.fusestatic = False
    spec.compiler.discardvisual = False
    for body in list(spec.bodies):
        if "accelerometer" in body.name:
            spec.detach_body(body)
    rotor = armatures(urdf_path)
    for joint in spec.joints:
        joint.armature = rotor.get(joint.name, 0.0)
        joint.name = PREFIX + joint.name
    # Each link's (single) child link position in its frame: the capsule's far end.
    children = {}
    for body in spec.bodies:
        child = body.first_body()
        if child is not None:
            children[body.name] = np.array(child.pos)
    for body in spec.bodies:
        if body.name == "world":
            continue
        name = body.name
        body.name = PREFIX + name
        end = children.get(name)
        if end is not None and np.linalg.norm(end) > 1e-3 and name != "link7":
            capsule = body.add_geom()
            capsule.name = f"{PREFIX}{name}_visual"
            capsule.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            capsule.fromto = [0.0, 0.0, 0.0, *end]
            capsule.size = [CAPSULE_RADIUS, 0.0, 0.0]
            capsule.contype = capsule.conaffinity = 0
            capsule.group = 1
            capsule.density = 0.0
            capsule.rgba = [0.9, 0.9, 0.9, 1.0]

    # fr3_link7's frame to the hand TCP: T = Trans(0, 0, FLANGE_Z + HAND_TCP_Z) RotZ(HAND_ROTATION).
    link7 = spec.find_body(PREFIX + "link7")
    t = np.array([0.0, 0.0, FLANGE_Z + HAND_TCP_Z])
    q_t = quat_z(HAND_ROTATION)
    r_t = mat(q_t)
    link7.pos = np.array(link7.pos) + mat(link7.quat) @ t
    link7.quat = quat_mul(link7.quat, q_t)
    joint7 = link7.first_joint()
    joint7.pos = -r_t.T @ t
    joint7.axis = r_t.T @ np.array(joint7.axis)
    ixx, iyy, izz, ixy, ixz, iyz = link7.fullinertia
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    inertia = r_t.T @ inertia @ r_t
    link7.fullinertia = [
        inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]
    ]
    link7.ipos = r_t.T @ (np.array(link7.ipos) - t)
    link8 = spec.find_body(PREFIX + "link8")
    link8.pos = -r_t.T @ t
    link8.quat = quat_z(-HAND_ROTATION)
    capsule = link7.add_geom()
    capsule.name = PREFIX + "link7_visual"
    capsule.type = mujoco.mjtGeom.mjGEOM_CAPSULE
    capsule.fromto = [0.0, 0.0, -(FLANGE_Z + HAND_TCP_Z), 0.0, 0.0, -HAND_TCP_Z]
    capsule.size = [CAPSULE_RADIUS, 0.0, 0.0]
    capsule.contype = capsule.conaffinity = 0
    capsule.group = 1
    capsule.density = 0.0
    return spec


def check(model, urdf_path):
    """The TCP body of `model` equals the plain URDF import's link7 composed with the hand TCP,
    at the FR3 home and at random joint positions; the dynamics agree (mass matrix, bias)."""
    plain = mujoco.MjModel.from_xml_path(urdf_path)
    a, b = mujoco.MjData(model), mujoco.MjData(plain)
    tcp = model.body(PREFIX + "link7").id
    plain7 = plain.body("link7").id
    rng = np.random.default_rng(13)
    home = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
    samples = [home] + [
        rng.uniform(plain.jnt_range[:, 0], plain.jnt_range[:, 1]) for _ in range(100)
    ]
    for q in samples:
        a.qpos[:], b.qpos[:] = q, q
        a.qvel[:] = b.qvel[:] = rng.normal(size=7)
        mujoco.mj_forward(model, a)
        mujoco.mj_forward(plain, b)
        rotation = b.xmat[plain7].reshape(3, 3)
        want = b.xpos[plain7] + rotation @ np.array([0.0, 0.0, FLANGE_Z + HAND_TCP_Z])
        want_rot = rotation @ mat(quat_z(HAND_ROTATION))
        assert np.allclose(a.xpos[tcp], want, atol=1e-9), (q, a.xpos[tcp], want)
        assert np.allclose(a.xmat[tcp].reshape(3, 3), want_rot, atol=1e-9)
        m_a, m_b = np.zeros((7, 7)), np.zeros((7, 7))
        mujoco.mj_fullM(model, m_a, a.qM)
        mujoco.mj_fullM(plain, m_b, b.qM)
        armature = np.diag(model.dof_armature)
        assert np.allclose(m_a - armature, m_b, atol=1e-9), "mass matrix"
        assert np.allclose(a.qfrc_bias, b.qfrc_bias, atol=1e-9), "bias forces"
    a.qpos[:] = home
    mujoco.mj_forward(model, a)
    return a.xpos[tcp]


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: fr3_mjcf.py URDF OUT.xml")
    urdf_path, out = sys.argv[1], sys.argv[2]
    spec = build(urdf_path)
    model = spec.compile()
    home_tcp = check(model, urdf_path)
    with open(out, "w") as f:
        f.write(spec.to_xml())
    print(f"fr3_mjcf: wrote {out} (home TCP {np.round(home_tcp, 4).tolist()} m)")


if __name__ == "__main__":
    main()
