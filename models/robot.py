"""COMAN in Pinocchio and FCL, loaded from models/coman/coman.urdf.

One description feeds every stage:

- the Pinocchio model (free-flyer root ``root_joint``: nq 30, nv 29) is built
  from the URDF with its geometry stripped (Pinocchio's URDF parser cannot
  read ``<capsule>`` and would only warn about it);
- the collision shapes are read from the URDF's ``<collision>`` elements by
  this module and placed in the frame of the Pinocchio joint that moves them;
- contact links, chains and precedence come from models/coman/contacts.yaml;
- the self-collision pairs are computed from the model by the rule of
  contacts.yaml's ``self_collision`` section: every pair of shapes more than
  three joints apart in the kinematic tree that is clear at the zero posture
  (the pairs it excludes are documented there, and the loader checks that the
  documentation matches).

Conventions: joint and shape names as in the URDF, quaternions given to and
returned by this API as w, x, y, z (Pinocchio stores x, y, z, w inside q).
"""

from __future__ import annotations

import functools
import itertools
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import fcl
import numpy as np
import pinocchio as pin
import yaml
from scipy.spatial.transform import Rotation

from mcplan.errors import ConfigError, InputError

MODEL_DIR = Path(__file__).resolve().parent / "coman"
URDF_PATH = MODEL_DIR / "coman.urdf"
CONTACTS_PATH = MODEL_DIR / "contacts.yaml"
ROOT_JOINT = "root_joint"


@dataclass(frozen=True)
class ContactLink:
    """A body part that may touch the scene (LFoot, RHand, LKnee, ...)."""
    name: str
    frame: str  # fixed frame on the touching shape's outer surface
    frame_id: int  # Pinocchio frame id
    shape: str  # the collision shape that touches
    chain: str  # left_arm, right_arm, left_leg, right_leg
    precedence: int  # rank inside the chain, 0 = closest to the trunk
    weight: float  # soft weight of the contact task inside its priority level


@dataclass
class CollisionShape:
    """A capsule or box rigidly attached to a Pinocchio joint."""
    name: str
    link: str  # URDF link that holds the collision element
    parent_joint: int  # Pinocchio joint id
    placement: pin.SE3  # shape frame in the joint frame (capsule axis = local z)
    kind: str  # 'capsule' | 'box'
    radius: float = 0.0  # capsule radius, m
    length: float = 0.0  # capsule length between the hemisphere centres, m
    size: tuple = ()  # box edge lengths, m
    geometry: object = field(default=None, repr=False)  # fcl.Capsule | fcl.Box


@dataclass(frozen=True)
class SelfCollisionRule:
    """Which shape pairs are checked for self-collision (contacts.yaml `self_collision`)."""
    joints_apart_more_than: int  # a pair is a candidate when its bodies are more joints apart than this
    zero_posture_clearance_m: float  # ... and is kept when at least this far apart at q = 0
    candidates: int  # shape pairs far enough apart in the tree


@dataclass
class PairDistance:
    """Signed distance between two shapes (negative = penetration) with world nearest points."""
    shape_a: str
    shape_b: str
    distance: float
    point_a: np.ndarray
    point_b: np.ndarray


@dataclass
class Robot:
    model: pin.Model
    urdf_path: Path
    joint_names: list[str]
    q_index: dict[str, int]
    v_index: dict[str, int]
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    contact_links: dict[str, ContactLink]
    shapes: list[CollisionShape]
    self_collision_pairs: list[tuple[str, str]]
    symmetric_pairs: list[tuple[str, str]]
    chains: dict[str, list[str]]
    excluded_pairs: list[dict]  # candidates closer than the clearance at q = 0: {pair, distance_at_zero_mm, why}
    self_collision_rule: SelfCollisionRule | None
    joint_links: dict[str, str]  # joint name -> the URDF link it moves (root_joint -> Waist)
    params: dict

    # ---------------------------------------------------------------- basics
    def create_data(self) -> pin.Data:
        return self.model.createData()

    @property
    def mass(self) -> float:
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def shape(self, name: str) -> CollisionShape:
        return self._shape_by_name[name]

    def is_sole(self, link: str) -> bool:
        """Whether the contact link touches with a foot box (a flat sole) rather than a capsule (a point)."""
        return self.shape(self.contact_links[link].shape).kind == "box"

    def joints_apart(self, shape_a: str, shape_b: str) -> int:
        """Moving joints on the kinematic-tree path between two shapes' bodies (0 on one body: a shape on a
        fixed link belongs to the body of the joint it hangs from)."""
        up_a, up_b = (self._ancestry(self.shape(s).parent_joint) for s in (shape_a, shape_b))
        common = next(j for j in up_a if j in up_b)
        return up_a.index(common) + up_b.index(common)

    def _ancestry(self, joint: int) -> list[int]:
        """The joint, its parent, ... up to the universe (0)."""
        chain = [joint]
        while chain[-1] > 0:
            chain.append(self.model.parents[chain[-1]])
        return chain

    def frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise KeyError(f"COMAN has no frame '{name}'")
        return self.model.getFrameId(name)

    # ---------------------------------------------------------------- configurations
    def q_from_joints(self, base_pos=(0.0, 0.0, 0.0), base_quat_wxyz=(1.0, 0.0, 0.0, 0.0),
                      joints=None) -> np.ndarray:
        """Pinocchio q from a base pose and joint angles (dict by name, or array in joint_names order)."""
        q = pin.neutral(self.model)
        q[:3] = base_pos
        w, x, y, z = np.asarray(base_quat_wxyz, dtype=float) / np.linalg.norm(base_quat_wxyz)
        q[3:7] = (x, y, z, w)
        if joints is None:
            return q
        if isinstance(joints, dict):
            unknown = sorted(set(joints) - set(self.q_index))
            if unknown:
                raise KeyError(f"unknown COMAN joints: {unknown}")
            for name, value in joints.items():
                q[self.q_index[name]] = value
        else:
            values = np.asarray(joints, dtype=float)
            if values.shape != (len(self.joint_names),):
                raise ValueError(f"expected {len(self.joint_names)} joint angles, got shape {values.shape}")
            q[[self.q_index[n] for n in self.joint_names]] = values
        return q

    def joints_from_q(self, q) -> dict[str, float]:
        return {name: float(q[self.q_index[name]]) for name in self.joint_names}

    def joint_array(self, q) -> np.ndarray:
        """The 23 joint angles of q in joint_names order."""
        return np.asarray(q)[[self.q_index[n] for n in self.joint_names]]

    @staticmethod
    def base_from_q(q) -> tuple[np.ndarray, np.ndarray]:
        """(position, quaternion w,x,y,z) of the root (Waist) frame."""
        x, y, z, w = q[3:7]
        return np.array(q[:3]), np.array([w, x, y, z])

    def random_q(self, rng: np.random.Generator, base_pos=(0.0, 0.0, 0.0), margin: float = 0.0) -> np.ndarray:
        """Joint angles uniform within limits (shrunk by ``margin`` rad), random base orientation."""
        joints = rng.uniform(self.lower + margin, self.upper - margin)
        quat_xyzw = Rotation.random(random_state=rng).as_quat()
        return self.q_from_joints(base_pos, np.roll(quat_xyzw, 1), joints)

    def home_joints(self) -> dict[str, float]:
        """Standing posture: knees bent by ``home_knee_flexion``, hips and ankles taking half each
        so the shins and thighs stay symmetric and the soles stay parallel to the pelvis."""
        knee = float(self.params["home_knee_flexion"])
        joints = {name: 0.0 for name in self.joint_names}
        for side in "LR":
            joints[f"{side}HipSag"] = -0.5 * knee
            joints[f"{side}KneeSag"] = knee
            joints[f"{side}AnkSag"] = -0.5 * knee
            joints[f"{side}Elbj"] = -float(self.params["home_elbow_flexion"])
        joints["LShLat"] = float(self.params["home_shoulder_abduction"])
        joints["RShLat"] = -float(self.params["home_shoulder_abduction"])
        return joints

    def home_q(self, x: float = 0.0, y: float = 0.0) -> np.ndarray:
        """The home posture with the pelvis above (x, y) and both soles flat on z = 0."""
        q = self.q_from_joints((x, y, 0.0), (1, 0, 0, 0), self.home_joints())
        data = self.create_data()
        pin.framesForwardKinematics(self.model, data, q)
        sole_z = min(data.oMf[self.frame_id(f)].translation[2] for f in ("l_sole", "r_sole"))
        q[2] -= sole_z
        return q

    # ---------------------------------------------------------------- kinematics
    def forward(self, q, data: pin.Data | None = None) -> pin.Data:
        data = data or self.create_data()
        pin.framesForwardKinematics(self.model, data, q)
        return data

    def frame_position(self, data: pin.Data, name: str) -> np.ndarray:
        return data.oMf[self.frame_id(name)].translation.copy()

    def shape_pose(self, data: pin.Data, shape: CollisionShape) -> pin.SE3:
        return data.oMi[shape.parent_joint] * shape.placement

    def shape_poses(self, data: pin.Data) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """name -> (R 3x3, p 3) of every shape in the world, after forward kinematics."""
        poses = {}
        for shape in self.shapes:
            m = self.shape_pose(data, shape)
            poses[shape.name] = (m.rotation.copy(), m.translation.copy())
        return poses

    # ---------------------------------------------------------------- distances (FCL)
    def collision_objects(self) -> dict[str, fcl.CollisionObject]:
        """One FCL object per shape; update with :meth:`place_objects` before querying."""
        return {s.name: fcl.CollisionObject(s.geometry, fcl.Transform()) for s in self.shapes}

    def place_objects(self, objects: dict[str, fcl.CollisionObject], data: pin.Data) -> None:
        for shape in self.shapes:
            m = data.oMi[shape.parent_joint] * shape.placement
            obj = objects[shape.name]
            obj.setRotation(m.rotation)
            obj.setTranslation(m.translation)

    def pair_distances(self, data: pin.Data, pairs=None, objects=None) -> list[PairDistance]:
        """Signed distances and world nearest points of ``pairs`` (default: the self-collision pairs)."""
        objects = objects or self.collision_objects()
        self.place_objects(objects, data)
        request = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
        out = []
        for a, b in pairs if pairs is not None else self.self_collision_pairs:
            result = fcl.DistanceResult()
            d = fcl.distance(objects[a], objects[b], request, result)
            out.append(PairDistance(a, b, float(d), np.array(result.nearest_points[0]),
                                    np.array(result.nearest_points[1])))
        return out

    def __post_init__(self):
        self._shape_by_name = {s.name: s for s in self.shapes}


# -------------------------------------------------------------------- loading

def _parse_urdf(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except FileNotFoundError:
        raise InputError("COMAN URDF not found", file=path) from None
    except ET.ParseError as exc:
        raise InputError(f"invalid URDF XML: {exc}", file=path, line=exc.position[0]) from None


def _without_geometry(root: ET.Element) -> str:
    """URDF text with every <collision>/<visual> removed: what Pinocchio needs, no parser warnings."""
    stripped = ET.fromstring(ET.tostring(root))
    for link in stripped.findall("link"):
        for tag in ("collision", "visual"):
            for el in link.findall(tag):
                link.remove(el)
    return ET.tostring(stripped, encoding="unicode")


def _origin(el: ET.Element | None) -> pin.SE3:
    if el is None:
        return pin.SE3.Identity()
    xyz = np.array([float(v) for v in el.get("xyz", "0 0 0").split()])
    rpy = [float(v) for v in el.get("rpy", "0 0 0").split()]
    return pin.SE3(Rotation.from_euler("xyz", rpy).as_matrix(), xyz)


def _collision_shapes(root: ET.Element, model: pin.Model, path: Path) -> list[CollisionShape]:
    shapes = []
    for link in root.findall("link"):
        for col in link.findall("collision"):
            name = col.get("name") or link.get("name")
            frame = model.frames[model.getFrameId(link.get("name"), pin.BODY)]
            placement = frame.placement * _origin(col.find("origin"))
            capsule, box = col.find("geometry/capsule"), col.find("geometry/box")
            if capsule is not None:
                r, length = float(capsule.get("radius")), float(capsule.get("length"))
                shapes.append(CollisionShape(name, link.get("name"), frame.parentJoint, placement, "capsule",
                                             radius=r, length=length, geometry=fcl.Capsule(r, length)))
            elif box is not None:
                size = tuple(float(v) for v in box.get("size").split())
                shapes.append(CollisionShape(name, link.get("name"), frame.parentJoint, placement, "box",
                                             size=size, geometry=fcl.Box(*size)))
            else:
                raise InputError(f"link {link.get('name')}: only capsule and box collisions are supported",
                                 file=path)
    return shapes


def _joint_limits(root: ET.Element, joint_names: list[str]) -> dict[str, np.ndarray]:
    limits = {j.get("name"): j.find("limit") for j in root.findall("joint") if j.get("type") == "revolute"}
    return {key: np.array([float(limits[n].get(key)) for n in joint_names])
            for key in ("lower", "upper", "velocity", "effort")}


def _joint_links(root: ET.Element) -> dict[str, str]:
    children = {j.find("child").get("link") for j in root.findall("joint")}
    base = [l.get("name") for l in root.findall("link") if l.get("name") not in children]
    links = {j.get("name"): j.find("child").get("link") for j in root.findall("joint")
             if j.get("type") != "fixed"}
    return {ROOT_JOINT: base[0], **links}


def _read_contacts(path: Path, model: pin.Model, shape_names: set[str]):
    try:
        spec = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError("contact description not found", file=path) from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"invalid YAML: {exc}", file=path) from None
    try:
        return _contact_description(spec, path, model, shape_names)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"malformed contact description ({type(exc).__name__}: {exc})", file=path) from None


def _contact_description(spec: dict, path: Path, model: pin.Model, shape_names: set[str]):
    chains = {name: list(order) for name, order in spec["chains"].items()}
    links = {}
    for name, entry in spec["contact_links"].items():
        if not model.existFrame(entry["frame"]):
            raise ConfigError(f"contact link {name}: no frame '{entry['frame']}' in the URDF", file=path)
        if entry["shape"] not in shape_names:
            raise ConfigError(f"contact link {name}: no collision shape '{entry['shape']}'", file=path)
        chain = entry["chain"]
        level = entry["level"]
        if level not in chains.get(chain, []):
            raise ConfigError(f"contact link {name}: '{level}' is not in chain {chain}", file=path)
        links[name] = ContactLink(name, entry["frame"], model.getFrameId(entry["frame"]), entry["shape"],
                                  chain, chains[chain].index(level), float(entry["weight"]))

    section = spec["self_collision"]
    rule = {"joints_apart_more_than": int(section["joints_apart_more_than"]),
            "zero_posture_clearance_m": float(section["zero_posture_clearance_m"]),
            "excluded_pairs": [dict(e, pair=list(e["pair"])) for e in section["excluded_pairs"]]}
    for entry in rule["excluded_pairs"]:
        for s in entry["pair"]:
            if s not in shape_names:
                raise ConfigError(f"self_collision.excluded_pairs {entry['pair']}: no shape '{s}'", file=path)
    symmetric = [tuple(p) for p in spec["symmetric_pairs"]]
    return links, chains, symmetric, rule


def _choose_self_collision_pairs(robot: Robot, rule: dict, path: Path) -> None:
    """Every shape pair more than `joints_apart_more_than` joints apart, less those closer than
    `zero_posture_clearance_m` at q = 0; those must be exactly the documented `excluded_pairs`."""
    apart, clearance = rule["joints_apart_more_than"], rule["zero_posture_clearance_m"]
    candidates = [(a.name, b.name) for a, b in itertools.combinations(robot.shapes, 2)
                  if robot.joints_apart(a.name, b.name) > apart]
    at_zero = robot.pair_distances(robot.forward(robot.q_from_joints()), candidates)
    too_close = {frozenset((d.shape_a, d.shape_b)): d.distance for d in at_zero if d.distance < clearance}
    documented = {frozenset(e["pair"]): e for e in rule["excluded_pairs"]}
    undocumented = sorted(sorted(p) for p in too_close.keys() - documented.keys())
    if undocumented:
        raise ConfigError(f"self-collision pair {undocumented[0]} is "
                          f"{too_close[frozenset(undocumented[0])] * 1e3:.1f} mm apart at the zero posture "
                          f"(< {clearance} m): document it in self_collision.excluded_pairs", file=path)
    stale = sorted(sorted(p) for p in documented.keys() - too_close.keys())
    if stale:
        raise ConfigError(f"self_collision.excluded_pairs {stale[0]} is not excluded by the rule (not more than "
                          f"{apart} joints apart, or at least {clearance} m apart at the zero posture)", file=path)
    robot.self_collision_pairs = [p for p in candidates if frozenset(p) not in too_close]
    robot.excluded_pairs = [documented[frozenset((d.shape_a, d.shape_b))] for d in at_zero
                            if frozenset((d.shape_a, d.shape_b)) in too_close]
    robot.self_collision_rule = SelfCollisionRule(apart, clearance, len(candidates))


def model_params() -> dict:
    """The `model:` section of config/defaults.yaml."""
    from mcplan.config import DEFAULTS_PATH, load_yaml
    section = load_yaml(DEFAULTS_PATH).get("model")
    if not isinstance(section, dict):
        raise ConfigError("missing 'model:' section", file=DEFAULTS_PATH)
    return section


def load_robot(params: dict | None = None, urdf_path: Path | str = URDF_PATH,
               contacts_path: Path | str = CONTACTS_PATH) -> Robot:
    """The COMAN robot (cached per parameter set and files). ``params`` = the `model:` config section."""
    params = params if params is not None else model_params()
    return _load_cached(json.dumps(params, sort_keys=True), str(urdf_path), str(contacts_path))


@functools.lru_cache(maxsize=8)
def _load_cached(params_json: str, urdf_path: str, contacts_path: str) -> Robot:
    path = Path(urdf_path)
    root = _parse_urdf(path)
    model = pin.buildModelFromXML(_without_geometry(root), pin.JointModelFreeFlyer(), ROOT_JOINT)
    joint_names = [n for n in model.names[1:] if n != ROOT_JOINT]
    q_index = {n: model.joints[model.getJointId(n)].idx_q for n in joint_names}
    v_index = {n: model.joints[model.getJointId(n)].idx_v for n in joint_names}
    limits = _joint_limits(root, joint_names)
    shapes = _collision_shapes(root, model, path)
    contacts = Path(contacts_path)
    links, chains, symmetric, rule = _read_contacts(contacts, model, {s.name for s in shapes})
    robot = Robot(model=model, urdf_path=path, joint_names=joint_names, q_index=q_index, v_index=v_index,
                  lower=limits["lower"], upper=limits["upper"], velocity_limit=limits["velocity"],
                  effort_limit=limits["effort"], contact_links=links, shapes=shapes,
                  self_collision_pairs=[], symmetric_pairs=symmetric, chains=chains, excluded_pairs=[],
                  self_collision_rule=None, joint_links=_joint_links(root), params=json.loads(params_json))
    _choose_self_collision_pairs(robot, rule, contacts)
    return robot
