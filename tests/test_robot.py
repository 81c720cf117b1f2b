"""Tests of fdi.robot: arm2dof against the closed-form planar 2R, example arms, load errors."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from fdi._data import data_dir
from fdi.errors import FdiError, RobotLoadError
from fdi.robot import Robot, available_robots

G = 9.81
ARM_URDF = data_dir("urdf") / "arm2dof.urdf"
RNG_SEED = 20240601


# -- closed-form planar 2R ------------------------------------------------------------------


class TwoLink:
    """Planar 2R in x-z, link i: mass m_i, COM c_i along the link, inertia I_i about the COM."""

    def __init__(self, robot: Robot) -> None:
        model = robot.model
        self.l1 = float(model.jointPlacements[2].translation[0])
        self.l2 = float(model.frames[robot.ee_frame_id].placement.translation[0])
        self.m = [float(model.inertias[i].mass) for i in (1, 2)]
        self.c = [float(model.inertias[i].lever[0]) for i in (1, 2)]
        self.inertia = [float(model.inertias[i].inertia[1, 1]) for i in (1, 2)]
        for i in (1, 2):  # the closed form assumes the COM on the link's x axis
            assert np.allclose(model.inertias[i].lever[1:], 0.0)

    def mass(self, q: np.ndarray) -> np.ndarray:
        (m1, m2), (c1, c2), (i1, i2), l1 = self.m, self.c, self.inertia, self.l1
        c = np.cos(q[1])
        m11 = i1 + i2 + m1 * c1**2 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * c)
        m12 = i2 + m2 * (c2**2 + l1 * c2 * c)
        m22 = i2 + m2 * c2**2
        return np.array([[m11, m12], [m12, m22]])

    def coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        # Christoffel form, h = -m2 l1 c2 sin q2
        h = -self.m[1] * self.l1 * self.c[1] * np.sin(q[1])
        return np.array([[h * v[1], h * (v[0] + v[1])], [-h * v[0], 0.0]])

    def gravity(self, q: np.ndarray) -> np.ndarray:
        # g = dV/dq, V = g (m1 c1 sin q1 + m2 (l1 sin q1 + c2 sin(q1 + q2)))
        (m1, m2), (c1, c2), l1 = self.m, self.c, self.l1
        c12 = np.cos(q[0] + q[1])
        return G * np.array(
            [m1 * c1 * np.cos(q[0]) + m2 * (l1 * np.cos(q[0]) + c2 * c12), m2 * c2 * c12]
        )

    def tip(self, q: np.ndarray) -> np.ndarray:
        x = self.l1 * np.cos(q[0]) + self.l2 * np.cos(q[0] + q[1])
        z = self.l1 * np.sin(q[0]) + self.l2 * np.sin(q[0] + q[1])
        return np.array([x, 0.0, z])


def _states(robot: Robot, n: int, seed: int = RNG_SEED) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    lo = np.maximum(robot.q_min, -np.pi)
    hi = np.minimum(robot.q_max, np.pi)
    q = rng.uniform(lo, hi, (n, robot.nv))
    v = rng.uniform(-2.0, 2.0, (n, robot.nv))
    tau = rng.uniform(-1.0, 1.0, (n, robot.nv)) * np.minimum(robot.effort_max, 100.0)
    return q, v, tau


def test_arm2dof_geometry_and_limits(arm2dof: Robot) -> None:
    ref = TwoLink(arm2dof)
    assert (ref.l1, ref.l2) == (0.5, 0.3)
    assert arm2dof.joint_names == ("shoulder", "elbow")
    assert arm2dof.ee_frame == "tool0" and arm2dof.nq == arm2dof.nv == 2
    np.testing.assert_allclose(arm2dof.q_max, np.deg2rad([120.0, 90.0]), atol=1e-6)
    np.testing.assert_allclose(arm2dof.q_min, -arm2dof.q_max)
    np.testing.assert_allclose(arm2dof.v_max, np.deg2rad([30.0, 30.0]), atol=1e-7)
    # joint axes (0, -1, 0): positive angles lift the arm2dof from +x toward +z
    np.testing.assert_allclose(
        arm2dof.end_effector_position(np.array([np.pi / 2, 0.0])), [0, 0, 0.8], atol=1e-12
    )


def test_arm2dof_inertias_match_the_stated_construction(arm2dof: Robot) -> None:
    rho = 2700.0

    def tube(length: float, b: float, h: float, t: float, x0: float) -> tuple:
        bi, hi = b - 2 * t, h - 2 * t
        mo, mi = rho * length * b * h, rho * length * bi * hi
        inertia = (
            np.array(
                [
                    mo * (b**2 + h**2) - mi * (bi**2 + hi**2),
                    mo * (length**2 + h**2) - mi * (length**2 + hi**2),
                    mo * (length**2 + b**2) - mi * (length**2 + bi**2),
                ]
            )
            / 12
        )
        return mo - mi, x0 + length / 2, inertia

    def cylinder_y(m: float, r: float, w: float, x: float) -> tuple:
        return (
            m,
            x,
            np.array([m * (3 * r**2 + w**2) / 12, m * r**2 / 2, m * (3 * r**2 + w**2) / 12]),
        )

    def disc_x(r: float, t: float, x: float) -> tuple:
        m = rho * np.pi * r**2 * t
        return (
            m,
            x,
            np.array([m * r**2 / 2, m * (3 * r**2 + t**2) / 12, m * (3 * r**2 + t**2) / 12]),
        )

    def combine(parts: list[tuple]) -> tuple:
        mass = sum(p[0] for p in parts)
        com = sum(p[0] * p[1] for p in parts) / mass
        inertia = sum(p[2] + p[0] * (p[1] - com) ** 2 * np.array([0.0, 1.0, 1.0]) for p in parts)
        return mass, com, inertia

    upper = combine([tube(0.5, 0.05, 0.10, 0.005, 0.0), cylinder_y(4.0, 0.06, 0.15, 0.5)])
    fore = combine([tube(0.28, 0.04, 0.08, 0.004, 0.0), disc_x(0.05, 0.02, 0.29)])
    for jid, (mass, com, inertia) in ((1, upper), (2, fore)):
        body = arm2dof.model.inertias[jid]
        assert body.mass == pytest.approx(mass, rel=1e-6)
        np.testing.assert_allclose(body.lever, [com, 0.0, 0.0], rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(body.inertia, np.diag(inertia), rtol=1e-5, atol=1e-12)


def test_arm2dof_effort_limits_follow_the_drives_and_hold_the_payload() -> None:
    loaded = Robot.load("arm2dof", payload_kg=20.0)
    # rated motor torque x ratio x efficiency
    np.testing.assert_allclose(
        loaded.effort_max, [3.18 * 100 * 0.90, 2.39 * 42 * 0.95**2], atol=0.01
    )
    static = loaded.gravity(np.zeros(2))  # full horizontal reach: the largest gravity load
    np.testing.assert_allclose(static, [188.755, 60.997], atol=0.01)
    assert np.all(loaded.effort_max > 1.45 * static)


def test_closed_form_mass_coriolis_gravity_forward_dynamics(arm2dof: Robot) -> None:
    ref = TwoLink(arm2dof)
    qs, vs, taus = _states(arm2dof, 20)
    for q, v, tau in zip(qs, vs, taus, strict=True):
        mass = arm2dof.mass_matrix(q)
        np.testing.assert_allclose(mass, ref.mass(q), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(mass, mass.T)
        assert np.linalg.eigvalsh(mass)[0] > 0.0
        np.testing.assert_allclose(arm2dof.coriolis(q, v), ref.coriolis(q, v), rtol=0, atol=1e-12)
        np.testing.assert_allclose(arm2dof.gravity(q), ref.gravity(q), rtol=0, atol=1e-10)
        # a = M^-1 (tau - C v - g)
        a_ref = np.linalg.solve(ref.mass(q), tau - ref.coriolis(q, v) @ v - ref.gravity(q))
        np.testing.assert_allclose(arm2dof.forward_dynamics(q, v, tau), a_ref, rtol=0, atol=1e-9)
        np.testing.assert_allclose(arm2dof.end_effector_position(q), ref.tip(q), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["arm2dof", "ur5", "panda"])
def test_inverse_of_forward_dynamics_round_trip(name: str) -> None:
    robot = Robot.load(name)
    for q, v, tau in zip(*_states(robot, 5), strict=True):
        a = robot.forward_dynamics(q, v, tau)
        np.testing.assert_allclose(robot.inverse_dynamics(q, v, a), tau, rtol=0, atol=1e-8)
        # tau = M a + C v + g
        rhs = robot.mass_matrix(q) @ a + robot.coriolis(q, v) @ v + robot.gravity(q)
        np.testing.assert_allclose(rhs, tau, rtol=0, atol=1e-8)


def test_coriolis_matrix_is_the_christoffel_factorisation(ur5: Robot) -> None:
    # dM/dt = C + C^T along q(t) = q + t v (central difference)
    h = 1e-6
    for q, v, _ in zip(*_states(ur5, 3), strict=True):
        dm = (ur5.mass_matrix(q + h * v) - ur5.mass_matrix(q - h * v)) / (2 * h)
        c = ur5.coriolis(q, v)
        np.testing.assert_allclose(dm, c + c.T, rtol=0, atol=1e-7)


@pytest.mark.parametrize("name", ["arm2dof", "ur5"])
def test_jacobian_against_finite_differences(name: str) -> None:
    robot = Robot.load(name)
    h = 1e-6
    for q in _states(robot, 3)[0]:
        jac = robot.jacobian(q)
        assert jac.shape == (6, robot.nv)
        pin.framesForwardKinematics(robot.model, robot.data, q)
        rot = robot.data.oMf[robot.ee_frame_id].rotation.copy()
        for k in range(robot.nv):
            dq = np.zeros(robot.nv)
            dq[k] = h
            dp = (robot.end_effector_position(q + dq) - robot.end_effector_position(q - dq)) / (
                2 * h
            )
            np.testing.assert_allclose(jac[:3, k], dp, rtol=0, atol=1e-8)
            pin.framesForwardKinematics(robot.model, robot.data, q + dq)
            # world angular velocity: log(R(q + dq) R(q)^T) / dq
            omega = pin.log3(robot.data.oMf[robot.ee_frame_id].rotation @ rot.T) / h
            np.testing.assert_allclose(jac[3:, k], omega, rtol=0, atol=1e-5)


def test_arm2dof_jacobian_closed_form(arm2dof: Robot) -> None:
    q = np.array([0.4, -0.7])
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q.sum()), np.cos(q.sum())
    expected = np.array(
        [
            [-0.5 * s1 - 0.3 * s12, -0.3 * s12],
            [0.0, 0.0],
            [0.5 * c1 + 0.3 * c12, 0.3 * c12],
            [0.0, 0.0],
            [-1.0, -1.0],  # rotation about -y
            [0.0, 0.0],
        ]
    )
    np.testing.assert_allclose(arm2dof.jacobian(q), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["arm2dof", "panda"])
def test_batch_equals_per_row(name: str) -> None:
    robot = Robot.load(name)
    q, v, tau = _states(robot, 4)
    calls = {
        "end_effector_position": (q,),
        "jacobian": (q,),
        "inverse_dynamics": (q, v, tau),
        "forward_dynamics": (q, v, tau),
        "mass_matrix": (q,),
        "coriolis": (q, v),
        "gravity": (q,),
    }
    for method, args in calls.items():
        batch = getattr(robot, method)(*args)
        rows = np.stack([getattr(robot, method)(*(a[i] for a in args)) for i in range(4)])
        assert batch.shape == rows.shape and batch.shape[0] == 4, method
        np.testing.assert_array_equal(batch, rows, err_msg=method)
        # lists work too, and give the same numbers
        np.testing.assert_array_equal(getattr(robot, method)(*(a.tolist() for a in args)), batch)


def test_results_are_not_views_of_pinocchio_data(arm2dof: Robot) -> None:
    q1, q2 = np.array([0.1, 0.2]), np.array([-0.5, 0.9])
    v = np.array([0.3, -0.4])
    for method, a1, a2 in [
        ("gravity", (q1,), (q2,)),
        ("mass_matrix", (q1,), (q2,)),
        ("coriolis", (q1, v), (q2, v)),
        ("forward_dynamics", (q1, v, v), (q2, v, v)),
        ("inverse_dynamics", (q1, v, v), (q2, v, v)),
        ("end_effector_position", (q1,), (q2,)),
        ("jacobian", (q1,), (q2,)),
    ]:
        first = getattr(arm2dof, method)(*a1)
        kept = first.copy()
        getattr(arm2dof, method)(*a2)
        np.testing.assert_array_equal(first, kept, err_msg=method)


def test_wrong_shapes_raise_a_clear_error(arm2dof: Robot) -> None:
    with pytest.raises(ValueError, match=re.escape("takes arrays of shape (2,) or (B, 2)")):
        arm2dof.forward_dynamics(np.zeros(3), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match=re.escape("got shapes [(4, 2), (3, 2)]")):
        arm2dof.coriolis(np.zeros((4, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="gravity"):
        arm2dof.gravity(np.zeros((2, 2, 2)))


def test_payload_adds_a_point_mass_at_the_end_effector(arm2dof: Robot) -> None:
    loaded = Robot.load("arm2dof", payload_kg=20.0)
    q0 = np.zeros(2)
    np.testing.assert_allclose(
        loaded.gravity(q0) - arm2dof.gravity(q0), [20 * G * 0.8, 20 * G * 0.3], rtol=0, atol=1e-10
    )
    # point mass m at tip p: dM = m Jv^T Jv
    q = np.array([0.3, -1.1])
    jv = arm2dof.jacobian(q)[:3]
    np.testing.assert_allclose(
        loaded.mass_matrix(q) - arm2dof.mass_matrix(q), 20.0 * jv.T @ jv, atol=1e-12
    )
    assert loaded.payload_kg == 20.0 and arm2dof.payload_kg == 0.0


def test_payload_does_not_change_the_callers_model(arm2dof: Robot) -> None:
    model = pin.Model(arm2dof.model)
    heavy = Robot(model, ee_frame="tool0", name="copy", payload_kg=5.0)
    assert model.inertias[2].mass == pytest.approx(arm2dof.model.inertias[2].mass)
    assert heavy.model.inertias[2].mass == pytest.approx(arm2dof.model.inertias[2].mass + 5.0)


def test_limits_are_read_only_copies(arm2dof: Robot) -> None:
    with pytest.raises(ValueError):
        arm2dof.q_max[0] = 10.0
    assert arm2dof.limits.joint_names == arm2dof.joint_names
    np.testing.assert_array_equal(arm2dof.limits.effort_max, arm2dof.effort_max)
    assert "arm2dof" in repr(arm2dof) and "tool0" in repr(arm2dof)


# -- other robots ---------------------------------------------------------------------------


def test_available_robots_lists_shipped_and_example_arms() -> None:
    names = available_robots()
    assert list(names)[0] == "arm2dof"
    assert {"ur5", "panda", "ur3", "ur10"} <= set(names)
    assert all(isinstance(d, str) and d for d in names.values())


@pytest.mark.parametrize("name", sorted(available_robots()))
def test_every_listed_robot_loads(name: str) -> None:
    robot = Robot.load(name)
    assert robot.name == name and robot.nq == robot.nv == len(robot.joint_names)
    assert robot.model.frames[robot.ee_frame_id].name == robot.ee_frame
    q = _states(robot, 1)[0][0]
    assert np.linalg.eigvalsh(robot.mass_matrix(q))[0] > 0.0
    assert np.all(robot.effort_max > 0) and np.all(robot.q_max > robot.q_min)


@pytest.mark.parametrize(("name", "nv", "ee"), [("ur5", 6, "tool0"), ("panda", 7, "panda_hand")])
def test_ur5_and_panda(name: str, nv: int, ee: str) -> None:
    robot = Robot.load(name)
    assert (robot.nv, robot.ee_frame) == (nv, ee)
    if name == "panda":
        assert not any("finger" in j for j in robot.joint_names)


def test_ur3_is_the_ur3(ur5: Robot) -> None:
    # UR3 reach: 0.24365 + 0.21325 m along x at q = 0
    ur3 = Robot.load("ur3")
    assert ur3.end_effector_position(np.zeros(6))[0] == pytest.approx(0.4569, abs=1e-4)
    assert ur5.end_effector_position(np.zeros(6))[0] == pytest.approx(0.81725, abs=1e-4)


def test_load_by_path_and_default_frame(tmp_path: Path) -> None:
    robot = Robot.load(ARM_URDF)
    assert (robot.name, robot.ee_frame, robot.urdf_path) == ("arm2dof", "tool0", ARM_URDF)
    text = ARM_URDF.read_text().replace('<link name="tool0"/>', '<link name="tip"/>')
    path = tmp_path / "no_tool0.urdf"
    path.write_text(text.replace('<child link="tool0"/>', '<child link="tip"/>'))
    assert Robot.load(str(path)).ee_frame == "tip"
    assert Robot.load("arm2dof", ee_frame="forearm").end_effector_position(
        np.zeros(2)
    ) == pytest.approx([0.5, 0.0, 0.0])


# -- load errors ----------------------------------------------------------------------------


def _bad(tmp_path: Path, old: str, new: str, name: str = "bad.urdf") -> Path:
    text = ARM_URDF.read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return path


FOREARM_INERTIAL = re.search(r'(<link name="forearm">.*?</inertial>)', ARM_URDF.read_text(), re.S)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.urdf"
    with pytest.raises(RobotLoadError, match=re.escape(f"{path}: no such URDF file")):
        Robot.load(path)


def test_malformed_xml_names_the_line(tmp_path: Path) -> None:
    lines = ARM_URDF.read_text().splitlines()
    lineno = next(i for i, s in enumerate(lines, 1) if '<link name="forearm">' in s)
    lines[lineno - 1] = '  <link name="forearm"'  # unterminated tag
    path = tmp_path / "broken.urdf"
    path.write_text("\n".join(lines))
    with pytest.raises(RobotLoadError, match=re.escape(f"{path}:") + r"\d+: malformed XML") as info:
        Robot.load(path)
    line = int(str(info.value).split(":")[1])
    assert lineno <= line <= lineno + 2


def test_unknown_name_lists_the_valid_ones() -> None:
    with pytest.raises(RobotLoadError, match="unknown robot 'ur55'; valid names: arm2dof, .*ur5"):
        Robot.load("ur55")


def test_no_movable_joint(tmp_path: Path) -> None:
    text = ARM_URDF.read_text().replace('type="revolute"', 'type="fixed"')
    path = tmp_path / "frozen.urdf"
    path.write_text(text)
    with pytest.raises(
        RobotLoadError, match=re.escape(f"{path}: robot 'arm2dof' has no movable joint")
    ):
        Robot.load(path)


def test_massless_moving_link_names_link_and_joint(tmp_path: Path) -> None:
    assert FOREARM_INERTIAL is not None
    path = _bad(tmp_path, FOREARM_INERTIAL.group(1), '<link name="forearm">')
    with pytest.raises(
        RobotLoadError,
        match=re.escape(f"{path}:")
        + r"\d+: link 'forearm', moved by revolute joint 'elbow', has no mass",
    ):
        Robot.load(path)


def test_point_mass_on_the_axis_fails_the_mass_matrix_check(tmp_path: Path) -> None:
    # the forearm's mass sits on the elbow axis with no inertia: column 2 of M is zero
    path = tmp_path / "onaxis.urdf"
    assert FOREARM_INERTIAL is not None
    on_axis = (
        '<link name="forearm">\n<inertial><origin xyz="0 0 0"/><mass value="1.0"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'
    )
    path.write_text(ARM_URDF.read_text().replace(FOREARM_INERTIAL.group(1), on_axis))
    with pytest.raises(
        RobotLoadError, match="not positive definite.*joint 'elbow' moves link 'forearm'"
    ):
        Robot.load(path)


@pytest.mark.parametrize("jtype", ["floating", "planar", "hinge"])
def test_unsupported_joint_type(tmp_path: Path, jtype: str) -> None:
    path = _bad(
        tmp_path, '<joint name="elbow" type="revolute">', f'<joint name="elbow" type="{jtype}">'
    )
    with pytest.raises(
        RobotLoadError,
        match=re.escape(
            f"joint 'elbow' has type '{jtype}', which is not supported; "
            "supported joint types: revolute, continuous, prismatic, fixed"
        ),
    ) as info:
        Robot.load(path)
    assert str(info.value).startswith(f"{path}:")


def test_missing_end_effector_frame_lists_the_frames() -> None:
    with pytest.raises(
        RobotLoadError,
        match=r"arm2dof\.urdf: end-effector frame 'hand' does not exist; "
        r"available frames: .*forearm.*tool0",
    ):
        Robot.load("arm2dof", ee_frame="hand")


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            '<child link="forearm"/>',
            '<child link="lower_arm"/>',
            "joint 'elbow' names child link 'lower_arm', which is not defined",
        ),
        (
            '<limit lower="-1.570796" upper="1.570796" velocity="0.5235988" effort="90.59"/>',
            "",
            "revolute joint 'elbow' needs <limit lower upper effort velocity>; "
            "missing: lower, upper, effort, velocity",
        ),
        (
            'effort="90.59"/>',
            "/>",
            "revolute joint 'elbow' needs <limit lower upper effort velocity>; missing: effort",
        ),
        ('<mass value="5.89"/>', '<mass value="-1"/>', "link 'upper_arm' has mass -1.0"),
        (
            'ixx="0.01420275"',
            'ixx="-0.5"',
            "link 'upper_arm' has an inertia tensor that is not positive semi-definite",
        ),
        ('<axis xyz="0 -1 0"/>', '<axis xyz="0 0 0"/>', "joint 'shoulder' has a zero <axis>"),
        (
            '<link name="tool0"/>',
            '<link name="tool0"/><link name="stray"/>',
            "one root; root links found: ['base_link', 'stray']",
        ),
    ],
)
def test_other_invalid_files(tmp_path: Path, old: str, new: str, message: str) -> None:
    path = _bad(tmp_path, old, new)
    with pytest.raises(RobotLoadError, match=re.escape(message)) as info:
        Robot.load(path)
    assert str(info.value).startswith(f"{path}")


def test_root_element_must_be_robot(tmp_path: Path) -> None:
    path = tmp_path / "robut.urdf"
    path.write_text(
        ARM_URDF.read_text().replace("<robot ", "<robut ").replace("</robot>", "</robut>")
    )
    with pytest.raises(
        RobotLoadError,
        match=re.escape(f"{path}:") + r"\d+: root element is <robut>, expected <robot>",
    ):
        Robot.load(path)


def test_negative_payload_and_errors_are_fdi_errors() -> None:
    with pytest.raises(FdiError, match="payload_kg must be a finite mass >= 0, got -1.0"):
        Robot.load("arm2dof", payload_kg=-1.0)
    assert issubclass(RobotLoadError, ValueError)


def test_pickles_after_batched_calls_and_gives_the_same_numbers():
    import pickle

    robot = Robot.load("arm2dof")
    rng = np.random.default_rng(3)
    q, v, tau = (rng.uniform(-1, 1, (4, 2)) for _ in range(3))
    a = robot.forward_dynamics(q, v, tau)  # creates the batched kernels' pool
    copy = pickle.loads(pickle.dumps(robot))
    np.testing.assert_array_equal(copy.forward_dynamics(q, v, tau), a)
    np.testing.assert_array_equal(copy.gravity(q), robot.gravity(q))


ELBOW_LIMIT = '<limit lower="-1.570796" upper="1.570796" velocity="0.5235988" effort="90.59"/>'


@pytest.mark.parametrize(
    ("limit", "message"),
    [
        (
            '<limit lower="0" upper="0" velocity="0.5235988" effort="90.59"/>',
            "revolute joint 'elbow' has an empty range: <limit lower=0 upper=0>; a moving "
            "joint needs lower < upper",
        ),
        (
            '<limit lower="1.0" upper="-1.0" velocity="0.5235988" effort="90.59"/>',
            "revolute joint 'elbow' has an empty range: <limit lower=1 upper=-1>",
        ),
        (
            '<limit lower="-1.570796" upper="1.570796" velocity="0.5235988" effort="0"/>',
            "revolute joint 'elbow' has <limit effort=0>; a moving joint needs effort > 0",
        ),
        (
            '<limit lower="-1.570796" upper="1.570796" velocity="0" effort="90.59"/>',
            "revolute joint 'elbow' has <limit velocity=0>; a moving joint needs velocity > 0",
        ),
        (
            '<limit lower="-1.570796" upper="1.570796" velocity="fast" effort="90.59"/>',
            "joint 'elbow': <limit velocity='fast'> is not a number",
        ),
        (
            '<limit lower="-inf" upper="1.570796" velocity="0.5235988" effort="90.59"/>',
            "joint 'elbow': <limit lower='-inf'> is not finite",
        ),
    ],
    ids=["zero-range", "reversed", "zero-effort", "zero-velocity", "not-a-number", "infinite"],
)
def test_unusable_joint_limits_are_refused_at_load_naming_the_joint(
    tmp_path: Path, limit: str, message: str
) -> None:
    text = ARM_URDF.read_text()
    assert text.count(ELBOW_LIMIT) == 1
    lineno = text[: text.index(ELBOW_LIMIT)].count("\n") + 1
    path = tmp_path / "limits.urdf"
    path.write_text(text.replace(ELBOW_LIMIT, limit))
    with pytest.raises(RobotLoadError, match=re.escape(f"{path}:{lineno}: {message}")):
        Robot.load(path)
