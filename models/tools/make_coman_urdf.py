"""Write models/coman/coman.urdf from the reference COMAN description.

    python -m models.tools.make_coman_urdf [--reference DIR] [--out FILE]

The reference (../shared/reference/coman beside the repository) is read in
place; only numbers are carried over:

- joints (names, origins, axes, position limits; velocity 4 rad/s, effort
  50 Nm) and link inertials from the compiled ``coman_no_forearms.urdf``;
- collision capsules from ``capsules/<Mesh>.capsule``. Each link's xacro
  names its simplified collision mesh and the mesh scale; the scale string
  (e.g. ``0.03937_-0.03937_0.03937``) only picks the mirror variant of the
  capsule, whose origin is already expressed in the link frame;
- the feet get the reference's flat foot box (0.2 x 0.1 x 0.04 m at
  (0.03, 0, -0.07)) instead of a capsule;
- visual geometry equals the collision geometry; no mesh files are used.

Contact frames are added on the OUTER SURFACE of the shape that touches, with
their z axis along the inward surface normal (pointing from the touched
surface into the robot, like the soles' z):

- ``l_sole``/``r_sole``: the reference sole frames, on the foot box bottom.
- ``l_elbow``/``r_elbow``: the lowest point of the elbow capsule when the
  forearm lies flat (direction -x of the Elb frame). The elbow capsule
  protrudes about 8 mm below the forearm capsule, so a flat forearm touches
  there and not on the forearm capsule.
- ``l_hand``/``r_hand``: on the rounded tip of the forearm capsule, in the
  direction -x of the Elb frame tilted by HAND_TILT towards the capsule's
  axis: the point that touches when the forearm slopes down to the table by
  that angle. (With the forearm level the elbow capsule would touch first.)
- ``l_knee``/``r_knee``: on the front (+x) side of the shin capsule,
  KNEE_BELOW_CENTRE below the centre of its upper hemisphere (which sits at
  the knee axis): the front line touches when the shin lies flat.
"""

from __future__ import annotations

import argparse
import math
import re
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mcplan.numbers import format_float

REPO = Path(__file__).resolve().parents[2]
DEFAULT_REFERENCE = REPO.parent / "shared" / "reference" / "coman"
DEFAULT_OUT = REPO / "models" / "coman" / "coman.urdf"

MESH_SCALE = 0.03937  # inch -> m, the reference meshes' unit
FOOT_BOX_SIZE = (0.2, 0.1, 0.04)  # m, the reference's flat foot
FOOT_BOX_XYZ = (0.03, 0.0, -0.07)  # m, in the foot link frame
HAND_TILT = math.radians(30.0)  # forearm slope towards the table for a hand contact
KNEE_BELOW_CENTRE = 0.005  # m along the shin axis below the upper hemisphere centre: a kneeling shin, its foot
                           # raised a few degrees, touches there (at 20 mm the frame swung 2-3 cm off its point)

# Fixed frames of the reference kept as they are (parent, name).
KEPT_FIXED = ["torso_joint", "imu_joint", "LForearmPlate", "RForearmPlate",
              "l_sole_joint", "r_sole_joint", "l_wrist_joint", "r_wrist_joint"]

# The xacro files given with the reference do not hold the Waist link; its
# simplified mesh is Waist.STL with the compiled URDF's collision origin.
WAIST_MESH = "Waist"


@dataclass
class Capsule:
    xyz: np.ndarray  # centre in the link frame, m
    rpy: np.ndarray  # URDF rpy (axis = local z)
    radius: float
    length: float  # between the hemisphere centres

    @property
    def rotation(self) -> np.ndarray:
        return Rotation.from_euler("xyz", self.rpy).as_matrix()

    def end_centres(self) -> tuple[np.ndarray, np.ndarray]:
        axis = self.rotation[:, 2]
        return self.xyz + 0.5 * self.length * axis, self.xyz - 0.5 * self.length * axis


@dataclass
class CollisionMesh:
    """A link's simplified collision mesh as the reference's xacro places it."""
    mesh: str
    scale: tuple[float, float, float]
    xyz: np.ndarray
    rpy: np.ndarray


def floats(text: str | None, default: str = "0 0 0") -> np.ndarray:
    return np.array([float(v) for v in (text or default).split()])


def read_capsules(reference: Path) -> dict[str, dict[str, Capsule]]:
    """mesh name -> {scale string -> Capsule}."""
    result = {}
    for path in sorted((reference / "capsules").glob("*.capsule")):
        variants = {}
        for link in ET.parse(path).getroot().findall("link"):
            origin = link.find("collision/origin")
            cyl = link.find("collision/geometry/cylinder")
            variants[link.get("name")] = Capsule(floats(origin.get("xyz")), floats(origin.get("rpy")),
                                                 float(cyl.get("radius")), float(cyl.get("length")))
        result[path.stem] = variants
    return result


def _expand_xacro(text: str) -> str:
    props = dict(re.findall(r'<xacro:property\s+name="(\w+)"\s+value="([^"]*)"', text))
    return re.sub(r"\$\{(\w+)\}", lambda m: props.get(m.group(1), m.group(0)), text)


def read_collision_meshes(reference: Path) -> dict[str, CollisionMesh]:
    """link name -> the simplified mesh its xacro collides with (round feet and hands skipped)."""
    meshes = {}
    for name in ("torso", "legs", "arms", "no_forearms"):
        text = _expand_xacro((reference / "xacro" / f"{name}.urdf.xacro").read_text())
        text = re.sub(r"<xacro:if value=\"\$\{GAZEBO_COMAN_USES_ROUND_FEET\}\">.*?</xacro:if>", "", text,
                      flags=re.S)
        for link_name, body in re.findall(r'<link name\s*="(\w+)">(.*?)</link>', text, flags=re.S):
            col = re.search(r"<collision>.*?</collision>", body, flags=re.S)
            mesh = col and re.search(r'simple/(\w+)\.STL"\s+scale="([^"]+)"', col.group(0))
            if not mesh:
                continue
            origin = re.search(r'<origin\s+xyz="([^"]+)"\s+rpy="([^"]+)"', col.group(0))
            scale = tuple(float(s) for s in mesh.group(2).split())
            meshes[link_name] = CollisionMesh(mesh.group(1), scale, floats(origin.group(1)),
                                              floats(origin.group(2)))
    waist = ET.parse(reference / "coman_no_forearms.urdf").getroot().find("link[@name='Waist']/collision/origin")
    meshes["Waist"] = CollisionMesh(WAIST_MESH, (MESH_SCALE,) * 3, floats(waist.get("xyz")),
                                    floats(waist.get("rpy")))
    return meshes


def scale_key(scale) -> str:
    """The .capsule variant name for a mesh scale: '0.03937_-0.03937_0.03937'."""
    return "_".join(f"{s:.5f}" for s in scale)


def link_capsules(reference: Path) -> dict[str, Capsule]:
    capsules = read_capsules(reference)
    return {link: capsules[m.mesh][scale_key(m.scale)]
            for link, m in read_collision_meshes(reference).items() if not link.endswith("Foot")}


# ---------------------------------------------------------------- contact frames

def frame_from_normal(point, inward_normal, forward) -> tuple[np.ndarray, np.ndarray]:
    """(xyz, rpy) of a frame at ``point`` with z = inward normal and x along ``forward`` (projected)."""
    z = inward_normal / np.linalg.norm(inward_normal)
    x = forward - forward.dot(z) * z
    x /= np.linalg.norm(x)
    rot = np.column_stack([x, np.cross(z, x), z])
    with warnings.catch_warnings():  # pitch +-90 deg is exact here; scipy only warns about uniqueness
        warnings.simplefilter("ignore", UserWarning)
        return point, Rotation.from_matrix(rot).as_euler("xyz")


def elbow_frame(elbow: Capsule):
    """Lowest point of the elbow capsule in direction -x of the Elb frame."""
    down = np.array([-1.0, 0.0, 0.0])
    end = max(elbow.end_centres(), key=lambda c: c.dot(down))
    return frame_from_normal(end + elbow.radius * down, -down, np.array([0.0, 0.0, -1.0]))


def hand_frame(forearm: Capsule, forearm_in_elb: np.ndarray):
    """Point on the forearm capsule's tip that touches with the forearm sloping HAND_TILT down."""
    upper, lower = (c + forearm_in_elb for c in forearm.end_centres())
    tip, other = (lower, upper) if lower[2] < upper[2] else (upper, lower)
    axis = (tip - other) / np.linalg.norm(tip - other)
    side = np.array([-1.0, 0.0, 0.0])
    side = side - side.dot(axis) * axis
    side /= np.linalg.norm(side)
    normal = math.cos(HAND_TILT) * side + math.sin(HAND_TILT) * axis
    return frame_from_normal(tip + forearm.radius * normal, -normal, axis)


def knee_frame(shin: Capsule):
    """Front line of the shin capsule, just below its upper hemisphere centre."""
    a, b = shin.end_centres()
    top, bottom = (a, b) if a[2] > b[2] else (b, a)
    down_axis = (bottom - top) / np.linalg.norm(bottom - top)
    front = np.array([1.0, 0.0, 0.0])
    front = front - front.dot(down_axis) * down_axis
    front /= np.linalg.norm(front)
    point = top + KNEE_BELOW_CENTRE * down_axis + shin.radius * front
    return frame_from_normal(point, -front, down_axis)


# ---------------------------------------------------------------- writing

def fmt(values) -> str:
    return " ".join(format_float(v) for v in values)


def origin_el(parent: ET.Element, xyz, rpy) -> None:
    ET.SubElement(parent, "origin", xyz=fmt(xyz), rpy=fmt(rpy))


def add_geometry(link: ET.Element, name: str, xyz, rpy, shape: dict) -> None:
    for tag in ("collision", "visual"):
        el = ET.SubElement(link, tag, name=name if tag == "collision" else f"{name}_visual")
        origin_el(el, xyz, rpy)
        geom = ET.SubElement(el, "geometry")
        ET.SubElement(geom, shape["kind"], **{k: v for k, v in shape.items() if k != "kind"})


def copy_inertial(link: ET.Element, ref_link: ET.Element) -> None:
    inertial = ref_link.find("inertial")
    if inertial is None:
        return
    out = ET.SubElement(link, "inertial")
    origin = inertial.find("origin")
    origin_el(out, floats(origin.get("xyz") if origin is not None else None),
              floats(origin.get("rpy") if origin is not None else None))
    ET.SubElement(out, "mass", value=format_float(inertial.find("mass").get("value")))
    inertia = inertial.find("inertia")
    ET.SubElement(out, "inertia", **{k: format_float(inertia.get(k))
                                     for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")})


def add_joint(robot: ET.Element, ref_joint: ET.Element) -> None:
    joint = ET.SubElement(robot, "joint", name=ref_joint.get("name"), type=ref_joint.get("type"))
    ET.SubElement(joint, "parent", link=ref_joint.find("parent").get("link"))
    ET.SubElement(joint, "child", link=ref_joint.find("child").get("link"))
    origin = ref_joint.find("origin")
    origin_el(joint, floats(origin.get("xyz")), floats(origin.get("rpy")))
    if ref_joint.get("type") == "revolute":
        ET.SubElement(joint, "axis", xyz=fmt(floats(ref_joint.find("axis").get("xyz"))))
        lim = ref_joint.find("limit")
        ET.SubElement(joint, "limit", lower=format_float(lim.get("lower")), upper=format_float(lim.get("upper")),
                      velocity=format_float(lim.get("velocity")), effort=format_float(lim.get("effort")))
        dyn = ref_joint.find("dynamics")
        if dyn is not None:
            ET.SubElement(joint, "dynamics", damping=format_float(dyn.get("damping")),
                          friction=format_float(dyn.get("friction")))


def add_contact_frame(robot: ET.Element, name: str, parent: str, xyz, rpy, how: str) -> None:
    robot.append(ET.Comment(f" {name}: {how} "))
    ET.SubElement(robot, "link", name=name)
    joint = ET.SubElement(robot, "joint", name=f"{name}_joint", type="fixed")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=name)
    origin_el(joint, xyz, rpy)


def build_urdf(reference: Path) -> ET.ElementTree:
    ref = ET.parse(reference / "coman_no_forearms.urdf").getroot()
    ref_links = {l.get("name"): l for l in ref.findall("link")}
    ref_joints = {j.get("name"): j for j in ref.findall("joint")}
    capsules = link_capsules(reference)

    robot = ET.Element("robot", name="coman")
    robot.append(ET.Comment(
        " Generated by models/tools/make_coman_urdf.py from the reference COMAN numbers; do not edit. "
        "Collision = visual = capsules (length between hemisphere centres) and flat foot boxes. "))

    revolute = [j for j in ref.findall("joint") if j.get("type") == "revolute"]
    moving = ["Waist"] + [j.find("child").get("link") for j in revolute]
    fixed_children = [ref_joints[j].find("child").get("link") for j in KEPT_FIXED]
    for name in moving + fixed_children:
        link = ET.SubElement(robot, "link", name=name)
        copy_inertial(link, ref_links[name])
        if name in capsules:
            c = capsules[name]
            add_geometry(link, name, c.xyz, c.rpy,
                         {"kind": "capsule", "radius": format_float(c.radius), "length": format_float(c.length)})
        elif name.endswith("Foot"):
            add_geometry(link, name, FOOT_BOX_XYZ, (0, 0, 0), {"kind": "box", "size": fmt(FOOT_BOX_SIZE)})
    for joint in revolute + [ref_joints[j] for j in KEPT_FIXED]:
        add_joint(robot, joint)

    forearm_plate = floats(ref_joints["LForearmPlate"].find("origin").get("xyz"))
    for side, prefix in (("l", "L"), ("r", "R")):
        xyz, rpy = elbow_frame(capsules[f"{prefix}Elb"])
        add_contact_frame(robot, f"{side}_elbow", f"{prefix}Elb", xyz, rpy,
                          "lowest point of the elbow capsule with the forearm flat (Elb -x)")
        xyz, rpy = hand_frame(capsules[f"{prefix}Forearm"], forearm_plate)
        add_contact_frame(robot, f"{side}_hand", f"{prefix}Elb", xyz, rpy,
                          f"forearm capsule tip, touching with the forearm sloping "
                          f"{math.degrees(HAND_TILT):.0f} deg down")
        xyz, rpy = knee_frame(capsules[f"{prefix}LowLeg"])
        add_contact_frame(robot, f"{side}_knee", f"{prefix}LowLeg", xyz, rpy,
                          f"front line of the shin capsule, {KNEE_BELOW_CENTRE * 1000:.0f} mm below "
                          f"its upper hemisphere centre")
    ET.indent(robot, space="  ")
    return ET.ElementTree(robot)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", type=Path, default=DEFAULT_REFERENCE)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    tree = build_urdf(args.reference)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tree.write(args.out, encoding="unicode", xml_declaration=True)
    with args.out.open("a") as f:
        f.write("\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
