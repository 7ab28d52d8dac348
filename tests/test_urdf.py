"""The URDF robot description: structure, limits, and inertials consistent with the dynamics.

The mass matrix and inverse dynamics are recomputed from the URDF's own inertials and joint
origins with the independent Newton-Euler reference of test_dynamics.py.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scara_common import kinematics as kin
from scara_common.urdf import robot_urdf
from scara_plant.robot import Robot

try:
    from test_dynamics import Body, rnea, rnea_mass_matrix, rpy_matrix
except ImportError:  # tests/ collected as a package
    from tests.test_dynamics import Body, rnea, rnea_mass_matrix, rpy_matrix

ROBOT = Robot.default()
P = ROBOT.params


def _floats(s: str) -> np.ndarray:
    return np.array([float(v) for v in s.split()])


def _parse(payload_kg: float = 0.0) -> ET.Element:
    return ET.fromstring(ROBOT.urdf(payload_kg))


def _chain(root: ET.Element) -> list[ET.Element]:
    """Joints from base_link to the last link, in order (the description must be a single chain)."""
    joints = {j.find("parent").get("link"): j for j in root.findall("joint")}
    out, link = [], "base_link"
    while link in joints:
        out.append(joints[link])
        link = joints[link].find("child").get("link")
    return out


def _chain_bodies(root: ET.Element) -> list[Body]:
    links = {lk.get("name"): lk for lk in root.findall("link")}
    bodies = []
    for j in _chain(root):
        o = j.find("origin")
        axis = j.find("axis")
        inertial = links[j.find("child").get("link")].find("inertial")
        if inertial is None:
            mass, com, inertia = 0.0, np.zeros(3), np.zeros((3, 3))
        else:
            io = inertial.find("origin")
            mass = float(inertial.find("mass").get("value"))
            com = _floats(io.get("xyz"))
            i = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
            tensor = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]],
                               [i["ixz"], i["iyz"], i["izz"]]])
            r = rpy_matrix(*_floats(io.get("rpy")))
            inertia = r @ tensor @ r.T
        ax = _floats(axis.get("xyz")) if axis is not None else np.array([0, 0, 1.0])
        bodies.append(Body(j.get("type"), _floats(o.get("xyz")), ax, mass, com, inertia, rpy=_floats(o.get("rpy"))))
    return bodies


def _tool_pose(root: ET.Element, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World position and rotation of the last frame of the chain (tool0 or payload)."""
    R, p, n = np.eye(3), np.zeros(3), 0
    for b in _chain_bodies(root):
        p = p + R @ b.xyz
        R = R @ rpy_matrix(*b.rpy)
        if b.kind == "revolute":
            R = R @ rpy_axis(b.axis, q[n])
            n += 1
        elif b.kind == "prismatic":
            p = p + q[n] * (R @ b.axis)
            n += 1
    return p, R


def rpy_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    assert np.allclose(np.abs(axis), [0, 0, 1])  # all SCARA joints turn about +-z
    return rpy_matrix(0.0, 0.0, angle * axis[2])


def _random_q(rng: np.random.Generator) -> np.ndarray:
    lo = np.array([j.lower for j in P.joints])
    hi = np.array([j.upper for j in P.joints])
    return lo + (hi - lo) * rng.random(4)


# --------------------------------------------------------------------------- structure


def test_urdf_parses_and_is_a_single_chain():
    text = ROBOT.urdf()
    assert text == robot_urdf(P) and text.startswith("<?xml")
    root = ET.fromstring(text)
    assert root.tag == "robot"
    names = [lk.get("name") for lk in root.findall("link")]
    assert names == ["base_link", "link_a", "link_b", "link_z", "link_w", "tool0"]
    chain = _chain(root)
    assert [j.get("name") for j in chain] == ["joint_a", "joint_b", "joint_z", "joint_w", "tool0_joint"]
    assert len(root.findall("joint")) == len(chain)  # nothing off the chain
    children = [j.find("child").get("link") for j in chain]
    assert children == names[1:]
    used = {m.get("name") for m in root.iter("material") if m.find("color") is None}
    defined = {m.get("name") for m in root.findall("material")}
    assert used <= defined


def test_joint_types_axes_and_limits():
    root = _parse()
    joints = {j.get("name"): j for j in root.findall("joint")}
    expect = {"joint_a": ("revolute", "0 0 1"), "joint_b": ("revolute", "0 0 1"),
              "joint_z": ("prismatic", "0 0 -1"), "joint_w": ("revolute", "0 0 1")}
    # effort: peak drive torque K_t * I_limit * n at the link (N m; N for Z), by hand for A and Z
    effort = {"joint_a": 1.21 * 0.0980665 * 16.0 * 100, "joint_z": 0.828 * 0.0980665 * 11.5 * 785.4}
    for i, (name, (kind, axis)) in enumerate(expect.items()):
        j = joints[name]
        assert j.get("type") == kind
        np.testing.assert_array_equal(_floats(j.find("axis").get("xyz")), _floats(axis))
        lim = j.find("limit")
        jp = P.joints[i]
        assert float(lim.get("lower")) == jp.lower and float(lim.get("upper")) == jp.upper
        assert float(lim.get("velocity")) == jp.max_speed and float(lim.get("effort")) > 0
        if name in effort:
            assert float(lim.get("effort")) == pytest.approx(effort[name], rel=1e-12)
    assert float(joints["joint_a"].find("limit").get("upper")) == pytest.approx(math.radians(120))
    assert float(joints["joint_z"].find("limit").get("upper")) == pytest.approx(0.150)
    assert joints["tool0_joint"].get("type") == "fixed"


def test_tool0_is_the_forward_kinematics_pose():
    root = _parse()
    rng = np.random.default_rng(1)
    for _ in range(100):
        q = _random_q(rng)
        x, y, z, phi = ROBOT.forward_kinematics(q)
        p, R = _tool_pose(root, q)
        np.testing.assert_allclose(p, [x, y, z + P.base_height_m], atol=1e-12)
        assert math.remainder(math.atan2(R[1, 0], R[0, 0]) - phi, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-12)  # tool z out of the flange, down
    # positive Z moves the tool down
    p0, _ = _tool_pose(root, np.zeros(4))
    p1, _ = _tool_pose(root, np.array([0.0, 0.0, 0.1, 0.0]))
    np.testing.assert_allclose(p1 - p0, [0.0, 0.0, -0.1], atol=1e-15)


# --------------------------------------------------------------------------- inertials


def test_inertials_equal_the_dynamics_parameters():
    root = _parse()
    links = {lk.get("name"): lk for lk in root.findall("link")}
    total = 0.0
    for name, lp, com in zip(
        ("link_a", "link_b", "link_z", "link_w"), P.links,
        ([0.203, 0, 0], [0.162, 0, 0], [0, 0, -0.025], [0, 0, -0.075]), strict=True,
    ):
        inertial = links[name].find("inertial")
        mass = float(inertial.find("mass").get("value"))
        assert mass == lp.mass_kg
        np.testing.assert_allclose(_floats(inertial.find("origin").get("xyz")), com, rtol=1e-15)
        assert float(inertial.find("inertia").get("izz")) == lp.izz_com_kgm2
        total += mass
    assert total == pytest.approx(16.81 + 8.71 + 0.3 + 0.97, rel=1e-15)
    withload = _parse(2.5)
    masses = [float(m.get("value")) for m in withload.iter("mass")]
    assert sum(masses) == pytest.approx(total + 2.5, rel=1e-15)
    with pytest.raises(ValueError, match="payload"):
        ROBOT.urdf(-1.0)


@pytest.mark.parametrize("payload_kg", [0.0, 1.5, 4.0])
def test_dynamics_recomputed_from_urdf_match(payload_kg):
    chain = _chain_bodies(_parse(payload_kg))
    rng = np.random.default_rng(int(payload_kg * 10))
    for _ in range(40):
        q = _random_q(rng)
        qd, qdd = rng.uniform(-4, 4, 4), rng.uniform(-20, 20, 4)
        d_ref = rnea_mass_matrix(chain, q)
        np.testing.assert_allclose(ROBOT.mass_matrix(q, payload_kg), d_ref, rtol=1e-9, atol=1e-12)
        tau_ref = rnea(chain, q, qd, qdd, P.gravity_m_s2)
        np.testing.assert_allclose(ROBOT.inverse_dynamics(q, qd, qdd, payload_kg), tau_ref, rtol=1e-9, atol=1e-9)


def test_kinematics_module_agrees_with_urdf_geometry():
    root = _parse()
    joints = {j.get("name"): j for j in root.findall("joint")}
    assert _floats(joints["joint_b"].find("origin").get("xyz"))[0] == P.a1_m
    assert _floats(joints["joint_z"].find("origin").get("xyz"))[0] == P.a2_m
    assert _floats(joints["joint_a"].find("origin").get("xyz"))[2] == P.base_height_m
    assert kin.forward_kinematics(P, np.zeros(4))[0] == pytest.approx(P.a1_m + P.a2_m)
