"""The project's COMAN against the reference description in ../shared/reference/coman (skipped without it)."""

import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from models.robot import URDF_PATH, _without_geometry
from mcplan.numbers import canonical_floats, format_float
from models.tools import make_coman_urdf as gen

REFERENCE = Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "coman"
MM = 1e-3

pytestmark = pytest.mark.skipif(not (REFERENCE / "coman_no_forearms.urdf").exists(),
                                reason="reference COMAN description (../shared/reference/coman) not present")


@pytest.fixture(scope="module")
def reference_root():
    return ET.parse(REFERENCE / "coman_no_forearms.urdf").getroot()


@pytest.fixture(scope="module")
def reference_model(reference_root):
    return pin.buildModelFromXML(_without_geometry(reference_root), pin.JointModelFreeFlyer())


def read_stl_vertices(path: Path) -> np.ndarray:
    """Distinct vertices of a binary STL file."""
    raw = path.read_bytes()
    count = int(np.frombuffer(raw, np.uint32, 1, 80)[0])
    record = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    triangles = np.frombuffer(raw, record, count, 84)["v"]
    return np.unique(triangles.reshape(-1, 3).astype(float), axis=0)


def test_committed_urdf_is_what_the_generator_writes(tmp_path):
    out = tmp_path / "coman.urdf"
    gen.main(["--reference", str(REFERENCE), "--out", str(out)])
    assert out.read_text() == URDF_PATH.read_text()


def test_joints_equal_the_reference(robot, reference_root):
    ours = {j.get("name"): j for j in ET.parse(URDF_PATH).getroot().findall("joint")}
    revolute = [j for j in reference_root.findall("joint") if j.get("type") == "revolute"]
    assert sorted(j.get("name") for j in revolute) == sorted(robot.joint_names)
    for ref in revolute:
        name = ref.get("name")
        i = robot.joint_names.index(name)
        lim = ref.find("limit")
        assert (robot.lower[i], robot.upper[i]) == (float(lim.get("lower")), float(lim.get("upper"))), name
        assert robot.velocity_limit[i] == float(lim.get("velocity")) == 4.0
        assert robot.effort_limit[i] == float(lim.get("effort")) == 50.0
        for tag in ("axis", "origin"):
            assert gen.floats(ours[name].find(tag).get("xyz")) == pytest.approx(gen.floats(ref.find(tag).get("xyz")),
                                                                                abs=1e-15)


def test_inertials_equal_the_reference(reference_root):
    ours = {l.get("name"): l for l in ET.parse(URDF_PATH).getroot().findall("link")}
    total = 0.0
    for ref in reference_root.findall("link"):
        inertial = ref.find("inertial")
        if inertial is None:
            continue
        mine = ours[ref.get("name")].find("inertial")
        assert float(mine.find("mass").get("value")) == float(inertial.find("mass").get("value"))
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            assert float(mine.find("inertia").get(key)) == float(inertial.find("inertia").get(key))
        assert gen.floats(mine.find("origin").get("xyz")) == pytest.approx(
            gen.floats(inertial.find("origin").get("xyz")), abs=1e-15)
        total += float(inertial.find("mass").get("value"))
    assert total == pytest.approx(28.893, abs=0.001)


def test_kinematics_equal_the_reference(robot, reference_model):
    """Soles and wrists (and every joint frame) match the reference URDF at random configurations."""
    ref_data = reference_model.createData()
    rng = np.random.default_rng(21)
    worst = 0.0
    for _ in range(50):
        q = robot.random_q(rng, base_pos=rng.uniform(-1, 1, 3))
        q_ref = pin.neutral(reference_model)
        q_ref[:7] = q[:7]
        for name, value in robot.joints_from_q(q).items():
            q_ref[reference_model.joints[reference_model.getJointId(name)].idx_q] = value
        pin.framesForwardKinematics(reference_model, ref_data, q_ref)
        data = robot.forward(q)
        for frame in ("l_sole", "r_sole", "l_wrist", "r_wrist", "torso"):
            ref = ref_data.oMf[reference_model.getFrameId(frame)]
            worst = max(worst, np.linalg.norm(ref.translation - data.oMf[robot.frame_id(frame)].translation))
            assert np.allclose(ref.rotation, data.oMf[robot.frame_id(frame)].rotation, atol=1e-9)
        for name in robot.joint_names:
            ref = ref_data.oMi[reference_model.getJointId(name)].translation
            worst = max(worst, np.linalg.norm(ref - data.oMi[robot.model.getJointId(name)].translation))
    assert worst <= 1e-6


def _fraction_inside(points, shape) -> float:
    a = shape.placement.act(np.array([0.0, 0.0, 0.5 * shape.length]))
    b = shape.placement.act(np.array([0.0, 0.0, -0.5 * shape.length]))
    t = np.clip((points - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    outside = np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1) - shape.radius
    return float(np.mean(outside <= 0.1 * MM))  # the fits are tight: vertices sit on the surface


def _mesh_in_joint_frame(robot, link: str, mesh: gen.CollisionMesh, scale=None) -> np.ndarray:
    vertices = read_stl_vertices(REFERENCE / "capsules" / f"{mesh.mesh}.STL") * np.array(scale or mesh.scale)
    in_link = Rotation.from_euler("xyz", mesh.rpy).apply(vertices) + mesh.xyz
    link_in_joint = robot.model.frames[robot.model.getFrameId(link, pin.BODY)].placement
    return in_link @ link_in_joint.rotation.T + link_in_joint.translation


def test_capsules_contain_their_meshes(robot):
    meshes = gen.read_collision_meshes(REFERENCE)
    masses = {l.get("name"): float(l.find("inertial/mass").get("value"))
              for l in ET.parse(URDF_PATH).getroot().findall("link") if l.find("inertial") is not None}
    shape_links = {s.link for s in robot.shapes}
    # every link with mass has geometry, except the ones too light to matter
    assert {l for l, m in masses.items() if l not in shape_links} == {"imu_link"} and masses["imu_link"] < 0.05
    assert set(meshes) == shape_links - {"LFoot", "RFoot"}
    for link, mesh in meshes.items():
        shape = next(s for s in robot.shapes if s.link == link)
        inside = _fraction_inside(_mesh_in_joint_frame(robot, link, mesh), shape)
        assert inside >= 0.95, (link, inside)


def test_capsule_fit_detects_a_mirrored_mesh(robot):
    """The check has teeth: the right hip motor's mesh mirrored (the left scale) leaves its capsule."""
    mesh = gen.read_collision_meshes(REFERENCE)["RHipMot"]
    mirrored = _mesh_in_joint_frame(robot, "RHipMot", mesh, scale=(mesh.scale[0], -mesh.scale[1], mesh.scale[2]))
    assert _fraction_inside(mirrored, robot.shape("RHipMot")) < 0.5


def test_elbow_frame_matches_the_measured_contact_point(robot):
    """A flat forearm was measured to touch at about (-0.0575, 0, -0.0285) in the Elb frame."""
    frame = robot.model.frames[robot.frame_id("l_elbow")]
    assert frame.placement.translation == pytest.approx([-0.0575, 0.0, -0.0285], abs=3 * MM)


def _nudged(text: str, counter: list) -> str:
    """Every number of every attribute moved 1 or 2 ulp up or down (alternating), as another machine might compute it."""
    def nudge(token: str) -> str:
        counter[0] += 1
        direction = np.inf if counter[0] % 2 else -np.inf
        value = float(token)
        for _ in range(1 + counter[0] % 3 // 2):
            value = np.nextafter(value, direction)
        return repr(float(value))

    def attribute(match) -> str:
        tokens = match.group(1).split()
        try:
            [float(t) for t in tokens]
        except ValueError:
            return match.group(0)
        return '="' + " ".join(nudge(t) for t in tokens) + '"' if tokens else match.group(0)

    return re.sub(r'="([^"]*)"', attribute, text)


def test_generator_output_is_stable_under_last_bit_changes_of_its_inputs(tmp_path):
    reference = tmp_path / "reference"
    shutil.copytree(REFERENCE, reference)
    counter = [0]
    for path in sorted(reference.rglob("*")):
        if path.suffix in (".urdf", ".xacro", ".capsule"):
            path.write_text(_nudged(path.read_text(), counter))
    assert counter[0] > 1000  # every joint, inertial and capsule number was moved
    out = tmp_path / "coman.urdf"
    gen.main(["--reference", str(reference), "--out", str(out)])
    assert out.read_bytes() == URDF_PATH.read_bytes()


def test_float_text_is_fixed_precision_without_negative_zero():
    assert format_float(0.000529330201357199) == format_float(0.0005293302013571991) == "0.000529330201357"
    assert [format_float(v) for v in (-0.0, 1e-17, -3e-16, 50.0, 4, "0.0245")] == ["0", "0", "0", "50", "4", "0.0245"]
    assert format_float(-0.05754520000000954) == "-0.0575452"
    assert canonical_floats({"a": [-0.0, 1.0000000000000002], "b": "x"}) == {"a": [0.0, 1.0], "b": "x"}
