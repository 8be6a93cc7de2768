"""Robot layer: the SR 60 against the paper's structure and a closed-form Lagrangian."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from scara_robust.cases import sr60 as paper
from scara_robust.errors import ParameterError, UnsupportedJointError, URDFError
from scara_robust.model.robot import Payload, load_robot
from scara_robust.model.uncertainty import UncertaintyBox

from .conftest import DATA

G = 9.81


def _sym(M: np.ndarray) -> np.ndarray:
    return np.triu(M) + np.triu(M, 1).T


def _random_states(n_states: int, seed: int = 7):
    rng = np.random.default_rng(seed)
    for _ in range(n_states):
        yield rng.uniform(-math.pi, math.pi, 4) * np.array([1, 1, 0.1, 1]), rng.normal(size=4)


def test_sr60_has_the_papers_structure(sr60):
    model = sr60.nominal_model
    data = model.createData()
    for q, _ in _random_states(25):
        H = _sym(pin.crba(model, data, q))
        # joint 3 is decoupled from the others
        assert np.all(np.abs(H[2, [0, 1, 3]]) < 1e-12)
        assert np.all(np.abs(H[[0, 1, 3], 2]) < 1e-12)
        # D14 = D24 = D44 (the tool roll inertia), as in the paper's equations
        assert H[0, 3] == pytest.approx(H[3, 3], abs=1e-12)
        assert H[1, 3] == pytest.approx(H[3, 3], abs=1e-12)
        g = pin.computeGeneralizedGravity(model, data, q)
        m3, m4 = paper.LINK_MASSES[2], paper.TABLE1[0][1]
        np.testing.assert_allclose(g, [0, 0, -(m3 + m4) * G, 0], atol=1e-9)


def test_sr60_masses_moved_by_each_joint(sr60):
    model = sr60.nominal_model
    data = model.createData()
    pin.computeSubtreeMasses(model, data)
    moved = [data.mass[model.getJointId(name)] for name in sr60.joint_names[:3]]
    # m1+m2+m3+m4, m2+m3+m4, m3+m4 with the paper's masses and the nominal payload
    np.testing.assert_allclose(moved, [33.0, 18.0, 6.0], atol=1e-12)


def test_sr60_joint_roles_and_friction(sr60):
    assert sr60.scara.is_scara
    assert [j.type for j in sr60.joints] == ["revolute", "revolute", "prismatic", "revolute"]
    np.testing.assert_allclose(sr60.joints[2].axis, [0, 0, -1])  # positive q3 down
    np.testing.assert_allclose(sr60.friction_nominal, [0.5, 0.5, 0.05, 0.5])
    data = sr60.arm_model.createData()
    pin.forwardKinematics(sr60.arm_model, data, np.zeros(4))
    p1 = data.oMi[2].translation - data.oMi[1].translation
    p2 = data.oMi[3].translation - data.oMi[2].translation
    assert np.linalg.norm(p1) == pytest.approx(paper.LINK_LENGTHS[0])
    assert np.linalg.norm(p2[:2]) == pytest.approx(paper.LINK_LENGTHS[1])


def _urdf_values():
    """Read the SR 60's inertial data straight from the XML (independent of the robot layer)."""
    root = ET.parse(paper.sr60_urdf_path()).getroot()
    links = {}
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        xyz = [float(v) for v in inertial.find("origin").get("xyz").split()]
        links[link.get("name")] = dict(
            m=float(inertial.find("mass").get("value")),
            c=xyz,
            izz=float(inertial.find("inertia").get("izz")),
        )
    joints = {
        j.get("name"): [float(v) for v in j.find("origin").get("xyz").split()]
        for j in root.findall("joint")
    }
    return links, joints


def _closed_form(q, qd, m_payload):
    """Textbook SCARA Lagrangian (planar 2-link arm + a point mass and a spinning tool).

    Every centre of mass beyond link 2 lies on the joint-3/4 axis, so the quill, flange and
    payload act as a point mass mE at the end of link 2 plus the spin inertias I3 (turning with
    q1 + q2) and I4 (turning with q1 + q2 + q4).
    """
    links, joints = _urdf_values()
    a = joints["joint2"][0]
    b = joints["joint3"][0]
    m1, c1, I1 = links["link1"]["m"], links["link1"]["c"][0], links["link1"]["izz"]
    m2, c2, I2 = links["link2"]["m"], links["link2"]["c"][0], links["link2"]["izz"]
    rho = paper.PAYLOAD_RADIUS_OF_GYRATION
    mE = links["link3"]["m"] + links["link4"]["m"] + m_payload
    I3 = links["link3"]["izz"]
    I4 = links["link4"]["izz"] + m_payload * rho**2
    c = math.cos(q[1])
    s = math.sin(q[1])
    H = np.zeros((4, 4))
    H[0, 0] = (
        I1
        + m1 * c1**2
        + I2
        + m2 * (a**2 + c2**2 + 2 * a * c2 * c)
        + mE * (a**2 + b**2 + 2 * a * b * c)
        + I3
        + I4
    )
    H[0, 1] = H[1, 0] = I2 + m2 * (c2**2 + a * c2 * c) + mE * (b**2 + a * b * c) + I3 + I4
    H[1, 1] = I2 + m2 * c2**2 + mE * b**2 + I3 + I4
    H[2, 2] = mE
    H[0, 3] = H[3, 0] = H[1, 3] = H[3, 1] = H[3, 3] = I4
    h = (m2 * a * c2 + mE * a * b) * s
    Cqd = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2, 0.0, 0.0])
    g = np.array([0.0, 0.0, -mE * G, 0.0])
    return H, Cqd, g


@pytest.mark.parametrize("m_payload", [2.0, 3.0, 4.0])
def test_sr60_matches_closed_form_lagrangian(sr60, m_payload):
    model = sr60.model_with_payload(m_payload)
    data = model.createData()
    for q, qd in _random_states(24, seed=int(m_payload)):
        H_ref, Cqd_ref, g_ref = _closed_form(q, qd, m_payload)
        H = _sym(pin.crba(model, data, q))
        g = pin.computeGeneralizedGravity(model, data, q)
        Cqd = pin.nonLinearEffects(model, data, q, qd) - g
        np.testing.assert_allclose(H, H_ref, atol=1e-9)
        np.testing.assert_allclose(Cqd, Cqd_ref, atol=1e-9)
        np.testing.assert_allclose(g, g_ref, atol=1e-9)


def _energy(model, data, q, qd):
    return pin.computeKineticEnergy(model, data, q, qd) + pin.computePotentialEnergy(model, data, q)


def _free_motion(sr60, friction):
    model = sr60.nominal_model
    data = model.createData()

    def rhs(_t, x):
        q, qd = x[:4], x[4:]
        return np.concatenate([qd, pin.aba(model, data, q, qd, -friction * qd)])

    x0 = np.array([0.1, -0.4, 0.0, 0.3, 1.5, -1.0, 0.2, 2.0])
    sol = solve_ivp(rhs, (0, 5), x0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    t = np.linspace(0, 5, 201)
    X = sol.sol(t)
    return np.array([_energy(model, data, X[:4, k], X[4:, k]) for k in range(t.size)])


def test_free_motion_conserves_energy(sr60):
    E = _free_motion(sr60, np.zeros(4))
    drift = np.max(np.abs(E - E[0])) / abs(E[0])
    assert drift < 1e-6


def test_free_motion_with_friction_decays(sr60):
    E = _free_motion(sr60, sr60.friction_nominal)
    assert np.all(np.diff(E) <= 1e-9)  # dE/dt = -qd' F qd <= 0
    assert E[-1] < E[0] - 1.0


def test_vertex_models_are_copies(sr60, box):
    before = sr60.arm_model.inertias[4].mass
    plant = sr60.plant(box, box.high)
    assert plant.model.inertias[4].mass == pytest.approx(before + box.high[0])
    assert sr60.arm_model.inertias[4].mass == before
    np.testing.assert_allclose(plant.friction, [0.8, 0.8, 0.08, 0.8])
    np.testing.assert_allclose(sr60.friction_nominal, [0.5, 0.5, 0.05, 0.5])
    with pytest.raises(ValueError):
        plant.friction[0] = 1.0


def test_friction_override(sr60):
    arm = load_robot(paper.sr60_urdf_path(), friction={"joint2": 0.9})
    np.testing.assert_allclose(arm.friction_nominal, [0.5, 0.9, 0.05, 0.5])
    arm = load_robot(paper.sr60_urdf_path(), friction=[0, 0, 0, 0])
    np.testing.assert_allclose(arm.friction_nominal, 0)
    with pytest.raises(ParameterError, match="unknown joint"):
        load_robot(paper.sr60_urdf_path(), friction={"elbow": 0.9})
    with pytest.raises(ParameterError, match="4 joints"):
        load_robot(paper.sr60_urdf_path(), friction=[0.1, 0.2])


def test_payload_at_chosen_joint_and_placement(sr60):
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.0, 0.0]
    pl = Payload("joint2", T, 2.0, np.zeros(3), np.zeros((3, 3)))
    arm = load_robot(paper.sr60_urdf_path(), payload=pl)
    model = arm.model_with_payload(2.0)
    data = model.createData()
    pin.computeSubtreeMasses(model, data)
    assert data.mass[model.getJointId("joint2")] == pytest.approx(12.0 + 3.0 + 2.0)
    assert data.mass[model.getJointId("joint3")] == pytest.approx(3.0)
    with pytest.raises(ParameterError, match="parent joint"):
        load_robot(
            paper.sr60_urdf_path(), payload=Payload("nope", T, 1.0, np.zeros(3), np.zeros((3, 3)))
        )
    with pytest.raises(ParameterError, match="rotation"):
        Payload("joint4", np.diag([2.0, 1, 1, 1]), 1.0, np.zeros(3), np.zeros((3, 3)))
    with pytest.raises(ParameterError, match="mass"):
        Payload("joint4", np.eye(4), -1.0, np.zeros(3), np.zeros((3, 3)))


def test_payload_round_trips_through_dict(sr60):
    d = sr60.payload.to_dict()
    back = Payload.from_dict(d)
    assert back.to_dict() == d


def test_plant_rejects_bad_parameters(sr60, box):
    with pytest.raises(ParameterError, match="non-finite"):
        sr60.plant(box, [np.nan, 0.5, 0.5, 0.05, 0.5])
    with pytest.raises(ParameterError, match="mass must be > 0"):
        sr60.plant(box, [-1.0, 0.5, 0.5, 0.05, 0.5])
    with pytest.raises(ParameterError, match=">= 0"):
        sr60.plant(box, [3.0, -0.5, 0.5, 0.05, 0.5])
    with pytest.raises(ParameterError, match="shape"):
        sr60.plant(box, [3.0])
    too_far = UncertaintyBox.from_rows([("Fv9", 0.5, 0.2, 0.8, "friction", 8)])
    with pytest.raises(ParameterError, match="joint index 8"):
        sr60.check_box(too_far)


# ------------------------------------------------------------------------------------------
# Other URDFs
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("relpath", "n", "reason"),
    [
        ("ur_description/urdf/ur5_robot.urdf", 6, "6 movable joints"),
        ("panda_description/urdf/panda.urdf", 9, "9 movable joints"),
        ("double_pendulum_description/urdf/double_pendulum.urdf", 2, "2 movable joints"),
    ],
)
def test_other_arms_are_not_scara(erd_dir, relpath, n, reason):
    arm = load_robot(erd_dir / relpath, allow_mimic=True)
    assert arm.n == n
    assert not arm.scara.is_scara
    assert reason in arm.scara.reason


def test_panda_mimic_needs_locking(erd_dir):
    path = erd_dir / "panda_description/urdf/panda.urdf"
    with pytest.raises(UnsupportedJointError, match="mimic"):
        load_robot(path)
    arm = load_robot(path, lock=["panda_finger_joint1", "panda_finger_joint2"])
    assert arm.n == 7
    assert arm.visual_model is not None and arm.visual_model.ngeoms > 0


def test_rotated_rrrp_scara_with_local_y_axes():
    arm = load_robot(DATA / "scara_rrrp_rotated.urdf")
    assert arm.scara.is_scara, arm.scara.reason
    assert arm.scara.order == "RRRP"
    assert [j.type for j in arm.joints] == ["revolute", "revolute", "continuous", "prismatic"]
    np.testing.assert_allclose(np.abs(arm.joints[0].axis), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(arm.joints[2].axis, -np.array(arm.joints[0].axis), atol=1e-12)
    assert math.isinf(arm.joints[2].lower)


def test_tilted_axis_is_not_scara():
    arm = load_robot(DATA / "tilted_rrrp.urdf")
    assert not arm.scara.is_scara
    assert "deg away" in arm.scara.reason and "j2" in arm.scara.reason


# ------------------------------------------------------------------------------------------
# Bad input
# ------------------------------------------------------------------------------------------

_LINK = '<link name="{n}"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>'


def _write(tmp_path, text, name="r.urdf"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _joint(name, jtype, parent, child, extra=""):
    lim = (
        '<limit lower="-1" upper="1" effort="1" velocity="1"/>'
        if jtype in ("revolute", "prismatic")
        else ""
    )
    return (
        f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>'
        f'<axis xyz="0 0 1"/>{lim}{extra}</joint>'
    )


def test_missing_file(tmp_path):
    with pytest.raises(URDFError, match="not found"):
        load_robot(tmp_path / "nope.urdf")


def test_malformed_xml(tmp_path):
    with pytest.raises(URDFError, match="not well-formed"):
        load_robot(_write(tmp_path, "<robot name='x'><link name='a'></robot>"))


def test_wrong_root(tmp_path):
    with pytest.raises(URDFError, match="expected <robot>"):
        load_robot(_write(tmp_path, "<sdf/>"))


def test_no_movable_joint(tmp_path):
    text = f'<robot name="x"><link name="a"/>{_LINK.format(n="b")}{_joint("j", "fixed", "a", "b")}</robot>'
    with pytest.raises(URDFError, match="no movable joint"):
        load_robot(_write(tmp_path, text))


def test_floating_base(tmp_path):
    text = f'<robot name="x"><link name="a"/>{_LINK.format(n="b")}{_joint("j", "floating", "a", "b")}</robot>'
    with pytest.raises(UnsupportedJointError, match="fixed-base"):
        load_robot(_write(tmp_path, text))


def test_mimic_joint(tmp_path):
    text = (
        f'<robot name="x"><link name="a"/>{_LINK.format(n="b")}{_LINK.format(n="c")}'
        f"{_joint('j1', 'revolute', 'a', 'b')}"
        + _joint("j2", "revolute", "b", "c", '<mimic joint="j1" multiplier="1"/>')
        + "</robot>"
    )
    with pytest.raises(UnsupportedJointError, match="--lock j2"):
        load_robot(_write(tmp_path, text))


def test_zero_inertia_subtree(tmp_path):
    text = (
        f'<robot name="x"><link name="a"/>{_LINK.format(n="b")}<link name="c"/>'
        f"{_joint('j1', 'revolute', 'a', 'b')}{_joint('j2', 'revolute', 'b', 'c')}</robot>"
    )
    path = _write(tmp_path, text)
    with pytest.raises(URDFError, match=r"\['j2'\] .* move no inertia"):
        load_robot(path, payload=None)
    # a payload on the bare joint makes the mass matrix regular
    pl = Payload("j2", np.eye(4), 1.0, np.array([0.1, 0.0, 0.0]), np.eye(3) * 0.01)
    assert load_robot(path, payload=pl).n == 2


def test_bad_numbers_in_urdf(tmp_path):
    bad = _joint("j", "revolute", "a", "b", '<dynamics damping="-1"/>')
    text = f'<robot name="x"><link name="a"/>{_LINK.format(n="b")}{bad}</robot>'
    with pytest.raises(URDFError, match="negative damping"):
        load_robot(_write(tmp_path, text))
    text = text.replace('damping="-1"', 'damping="nan"')
    with pytest.raises(URDFError, match="not finite"):
        load_robot(_write(tmp_path, text))


def test_unknown_lock_name(sr60):
    with pytest.raises(URDFError, match="cannot lock"):
        load_robot(paper.sr60_urdf_path(), lock=["gripper"])


def test_external_entity_is_not_read(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET-CONTENT")
    text = (
        f'<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY xxe SYSTEM "file://{secret}">]>'
        f'<robot name="&xxe;"><link name="a"/>{_LINK.format(n="b")}{_joint("j", "revolute", "a", "b")}</robot>'
    )
    with pytest.raises(URDFError, match="entities") as info:
        load_robot(_write(tmp_path, text))
    assert "TOP-SECRET" not in str(info.value)


def test_entity_bomb_fails_fast(tmp_path):
    ents = ['<!ENTITY e0 "lol">'] + [
        f'<!ENTITY e{k} "{("&e" + str(k - 1) + ";") * 10}">' for k in range(1, 12)
    ]
    text = f'<?xml version="1.0"?><!DOCTYPE robot [{"".join(ents)}]><robot name="&e11;"><link name="a"/></robot>'
    import tracemalloc

    tracemalloc.start()
    with pytest.raises(URDFError, match="entities"):
        load_robot(_write(tmp_path, text))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 50e6  # 10**11 "lol"s would be 300 GB
