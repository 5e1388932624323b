"""Apply models/xsens_to_coman.yaml: Xsens segment orientations -> COMAN's 23 joint angles.

Read models/xsens_to_coman.yaml first: it explains the frames and the chain
kinds.  In short, every COMAN link is attached to an Xsens segment with the
fixed rotation ``A[segment]`` it has when the human stands in Xsens's
identity pose (computed here from COMAN's own forward kinematics at each
chain's ``identity_pose``), so that

    COMAN link rotation in the world = R_segment(t) @ A[segment]

and a chain's COMAN rotation is ``A[parent]^T R_parent^T R_child A[child]``,
decomposed onto COMAN's joint axes.  For a limb, ``A`` of the proximal link
also turns COMAN's real bone (shoulder centre to elbow, which leans 4.8° off
the link's -z) onto the human segment.  Everything is vectorised over frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from mcplan.errors import ConfigError
from stages.retarget import rotations as rot

MAP_PATH = Path(__file__).resolve().parents[2] / "models" / "xsens_to_coman.yaml"
CHAIN_KINDS = ("rotation3", "rotation2", "limb")
# COMAN's limbs hang along -z of their link frames at q = 0 (all URDF origins have rpy 0).
BONE = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True)
class JointAxis:
    """A revolute joint as the decomposition needs it: axis in the parent link frame, limits."""
    name: str
    axis: np.ndarray
    lower: float
    upper: float


@dataclass
class Chain:
    name: str
    kind: str
    parent: str                      # Xsens segment of the chain's COMAN parent link
    child: str                       # Xsens segment of the proximal link (rotation kinds: the child)
    distal: str | None               # limb only: the segment beyond the hinge
    joints: list[JointAxis]
    identity_pose: dict[str, float]  # rad
    # limb only: unit directions of COMAN's proximal and distal bones in their own link frames at q = 0
    bones: tuple = (BONE, BONE)
    lower: np.ndarray = field(init=False)
    upper: np.ndarray = field(init=False)

    def __post_init__(self):
        self.lower = np.array([j.lower for j in self.joints])
        self.upper = np.array([j.upper for j in self.joints])
        if self.kind == "limb":
            twist, hinge = self.joints[2].axis, self.joints[3].axis
            if (np.linalg.norm(np.cross(twist, BONE)) > 1e-6
                    or max(abs(hinge @ BONE), *(abs(hinge @ b) for b in self.bones)) > 1e-6):
                raise ConfigError(f"chain '{self.name}': a limb needs its twist axis along -z and its hinge "
                                  "axis across both bones", file=MAP_PATH)

    @property
    def bone_tilt(self) -> float:
        """Angle about the hinge axis from -z to COMAN's proximal bone (the elbow sits off the twist axis)."""
        hinge = self.joints[3].axis
        return float(rot.signed_angle(hinge, BONE[None], self.bones[0][None])[0])

    @property
    def segments(self) -> list[str]:
        return [s for s in (self.parent, self.child, self.distal) if s]

    def link_rotation(self, angles: dict[str, float]) -> tuple[np.ndarray, np.ndarray | None]:
        """COMAN rotation of the proximal link (and of the distal link for a limb) in the parent frame."""
        r = np.eye(3)
        count = 3 if self.kind == "limb" else len(self.joints)
        for joint in self.joints[:count]:
            r = r @ rot.axis_angle(joint.axis, [angles.get(joint.name, 0.0)])[0]
        if self.kind != "limb":
            return r, None
        hinge = self.joints[3]
        return r, r @ rot.axis_angle(hinge.axis, [angles.get(hinge.name, 0.0)])[0]


class XsensToComan:
    """The joint map: ``map(rotations)`` -> (N, 23) COMAN joint angles in ``joint_names`` order."""

    def __init__(self, chains: list[Chain], joint_names: list[str], sign: dict[str, float],
                 offset: dict[str, float], params: dict):
        self.chains = chains
        self.joint_names = list(joint_names)
        self.sign = np.array([sign[n] for n in self.joint_names])
        self.offset = np.array([offset[n] for n in self.joint_names])
        self.params = params
        self.alignment = self._alignments()
        self.lower = np.empty(len(self.joint_names))
        self.upper = np.empty(len(self.joint_names))
        for chain in chains:
            for joint in chain.joints:
                i = self.joint_names.index(joint.name)
                self.lower[i], self.upper[i] = joint.lower, joint.upper

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_robot(cls, robot, params: dict, path: Path = MAP_PATH) -> "XsensToComan":
        """Build the map with the joint axes and limits of the Pinocchio model."""
        return cls.from_axes(joint_axes_from_model(robot), robot.joint_names, params, path,
                             bones=bones_from_model(robot, load_map(path)))

    @classmethod
    def from_axes(cls, axes: dict[str, JointAxis], joint_names, params: dict,
                  path: Path = MAP_PATH, bones: dict | None = None) -> "XsensToComan":
        """``bones``: chain -> (proximal, distal) bone directions; straight along -z when not given."""
        spec = load_map(path)
        missing = sorted(set(spec["joints"]) ^ set(joint_names))
        if missing:
            raise ConfigError(f"joint map and COMAN model disagree on joints {missing}", file=path)
        chains = []
        for name, c in spec["chains"].items():
            joints = [axes[j] for j in c["coman_joints"]]
            pose = {k: np.radians(float(v)) for k, v in (c.get("identity_pose_deg") or {}).items()}
            chains.append(Chain(name=name, kind=c["kind"], parent=c["parent"],
                                child=c.get("proximal", c.get("child")), distal=c.get("distal"),
                                joints=joints, identity_pose=pose,
                                bones=(bones or {}).get(name, (BONE, BONE))))
        sign = {n: float(j["sign"]) for n, j in spec["joints"].items()}
        offset = {n: float(j["offset"]) for n, j in spec["joints"].items()}
        return cls(chains, joint_names, sign, offset, params)

    def _alignments(self) -> dict[str, np.ndarray]:
        """A[segment]: COMAN link rotation (in the pelvis frame) at Xsens's identity pose."""
        align = {}
        pending = list(self.chains)
        roots = {c.parent for c in self.chains} - {s for c in self.chains for s in c.segments[1:]}
        for root in roots:
            align[root] = np.eye(3)
        while pending:
            ready = [c for c in pending if c.parent in align]
            if not ready:
                raise ConfigError(f"chains {[c.name for c in pending]} do not connect to the pelvis", file=MAP_PATH)
            for chain in ready:
                proximal, distal = chain.link_rotation(chain.identity_pose)
                align[chain.child] = align[chain.parent] @ proximal
                if chain.distal:
                    align[chain.distal] = align[chain.parent] @ distal
                    # COMAN's proximal bone leans off its twist axis: turn the link so that the bone,
                    # not the link's -z, follows the human segment
                    tilt = rot.axis_angle(chain.joints[3].axis, [-chain.bone_tilt])[0]
                    align[chain.child] = align[chain.child] @ tilt
                pending.remove(chain)
        return align

    @property
    def segments(self) -> list[str]:
        return sorted({s for c in self.chains for s in c.segments})

    # ------------------------------------------------------------------ mapping
    def map(self, rotations: dict[str, np.ndarray]) -> np.ndarray:
        """Xsens segment rotations (name -> (N, 3, 3), world frame) -> (N, 23) joint angles (rad).

        The exact map: an angle may lie outside COMAN's limits (see ``map_within_limits``).
        """
        return self.map_within_limits(rotations)[0]

    def map_within_limits(self, rotations: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """(exact angles, angles within the position limits), both (N, 23) in ``joint_names`` order.

        Within limits, a waist or ankle angle is clamped; a limb whose exact
        angles leave the limits is refitted (``fit_limb``): the angles inside
        the limits whose proximal and distal segment directions are closest to
        the human's, which is much closer than clamping each angle on its own.
        """
        missing = [s for s in self.segments if s not in rotations]
        if missing:
            raise KeyError(f"Xsens segments missing: {missing}")
        n = len(next(iter(rotations.values())))
        rotations = self._link_rotations(rotations)
        exact = np.zeros((n, len(self.joint_names)))
        fitted = np.zeros_like(exact)
        for chain in self.chains:
            columns = [self.joint_names.index(j.name) for j in chain.joints]
            sign, offset = self.sign[columns], self.offset[columns]
            angles, targets = self._chain_angles(chain, rotations)
            q = rot.wrap_into(sign * angles + offset, chain.lower, chain.upper)
            inside = np.clip(q, chain.lower, chain.upper)
            if chain.kind == "limb":
                outside = np.flatnonzero(np.any(q != inside, axis=1))
                if len(outside):
                    # refit only where clamping each angle turns a segment further than the tolerance
                    proximal, distal, _ = limb_directions(chain, (inside[outside] - offset) * sign)
                    cos_tol = np.cos(np.radians(float(self.params["limb_fit_tolerance_deg"])))
                    worst = np.minimum(np.einsum("ni,ni->n", proximal, targets[0][outside]),
                                       np.einsum("ni,ni->n", distal, targets[1][outside]))
                    outside = outside[worst < cos_tol]
                if len(outside):
                    # fit in the decomposition's own angles, whose limits follow from sign and offset
                    raw_lo = np.minimum((chain.lower - offset) * sign, (chain.upper - offset) * sign)
                    raw_hi = np.maximum((chain.lower - offset) * sign, (chain.upper - offset) * sign)
                    start = np.clip((inside[outside] - offset) * sign, raw_lo, raw_hi)
                    best = fit_limb(chain, start, targets[0][outside], targets[1][outside], raw_lo, raw_hi,
                                    self.params)
                    inside[outside] = sign * best + offset
            exact[:, columns] = q
            fitted[:, columns] = inside
        return exact, fitted

    def _link_rotations(self, rotations) -> dict[str, np.ndarray]:
        """COMAN link rotation in the world per Xsens segment: R_segment A[segment]."""
        out = {}
        for segment in self.segments:
            align = self.alignment[segment]
            out[segment] = rotations[segment] if np.allclose(align, np.eye(3)) else rotations[segment] @ align
        return out

    @staticmethod
    def _relative(links, parent: str, child: str) -> np.ndarray:
        """COMAN rotation of ``child``'s link in ``parent``'s link frame: (R_p A_p)^T R_c A_c."""
        return rot.transpose(links[parent]) @ links[child]

    def _chain_angles(self, chain: Chain, rotations) -> np.ndarray:
        relative = self._relative(rotations, chain.parent, chain.child)
        axes = [j.axis for j in chain.joints]
        if chain.kind == "rotation3":
            return rot.decompose_within(relative, axes, chain.lower, chain.upper), None
        if chain.kind == "rotation2":
            third = np.cross(axes[0], axes[1])     # a virtual twist axis, dropped
            return rot.decompose_within(relative, (axes[0], axes[1], third), chain.lower, chain.upper, keep=2), None
        return self._limb_angles(chain, relative, rotations)

    def _limb_angles(self, chain: Chain, proximal_rot: np.ndarray, rotations):
        """3-DOF proximal joint + hinge; see the `limb` kind in models/xsens_to_coman.yaml.

        Returns the (N, 4) angles and the human's proximal and distal segment
        directions in the chain's parent frame (the targets of ``fit_limb``).
        """
        n1, n2, n3, hinge = (j.axis for j in chain.joints)
        bone_proximal, bone_distal = chain.bones
        lower, upper = chain.lower, chain.upper
        sag, lat, twist_rot = rot.decompose_within(proximal_rot, (n1, n2, n3), lower[:3], upper[:3]).T
        distal_dir = self._relative(rotations, chain.parent, chain.distal) @ BONE   # the human's distal segment
        proximal_dir = proximal_rot @ bone_proximal                               # the human's proximal segment
        bend = np.arccos(np.clip(np.einsum("ni,ni->n", proximal_dir, distal_dir), -1.0, 1.0))  # 0 = straight
        lo, hi = np.radians(self.params["twist_from_hinge_deg"])
        weight = np.clip((bend - lo) / max(hi - lo, 1e-9), 0.0, 1.0)
        # COMAN's proximal bone leans off the twist axis, so the twist moves it a little: alternate
        # sag/lat (putting the bone back on the human's) and twist (from the hinge plane); a bone
        # along the twist axis (the legs) needs no pass
        passes = 0 if abs(chain.bone_tilt) < 1e-9 else int(self.params["limb_bone_passes"])
        k = rot.rotate(n2, -lat, rot.rotate(n1, -sag, distal_dir))       # (R1 R2)^T distal_dir
        twist_dir, side = self._twist_from_hinge_plane(n3, hinge, k, lower, upper)
        twist = twist_rot + weight * (np.mod(twist_dir - twist_rot + np.pi, rot.TWO_PI) - np.pi)
        for _ in range(passes):
            sag, lat = swing_onto(n1, n2, rot.rotate_fixed(n3, twist, bone_proximal), proximal_dir, lat)
            k = rot.rotate(n2, -lat, rot.rotate(n1, -sag, distal_dir))
            twist_dir = rot.signed_angle(n3, side[:, None] * np.cross(hinge, BONE), k - (k @ BONE)[:, None] * BONE)
            twist = twist_rot + weight * (np.mod(twist_dir - twist_rot + np.pi, rot.TWO_PI) - np.pi)
        # hinge angle in the plane the final twist defines (exact when weight = 1)
        in_plane = rot.rotate(n3, -twist, k)
        hinge_angle = rot.signed_angle(hinge, np.broadcast_to(bone_distal, k.shape), in_plane)
        angles = np.stack([sag, lat, twist, hinge_angle], axis=1)
        return angles, (proximal_dir, distal_dir)

    @staticmethod
    def _twist_from_hinge_plane(n3, hinge, k, lower, upper) -> tuple[np.ndarray, np.ndarray]:
        """The twist about n3 that puts direction k (frame before the twist) into the hinge's plane;
        of its two solutions (hinge bent either way) the one that violates the limits least, and
        which one it is (+1 / -1, the side the hinge bends to)."""
        along = k @ BONE
        perpendicular = k - along[:, None] * BONE                     # k across the twist axis
        bend = np.arctan2(np.linalg.norm(perpendicular, axis=1), along)   # about the hinge angle's size
        swing = np.cross(hinge, BONE)               # where a positive hinge angle moves the bone
        candidates = []
        for side in (1.0, -1.0):
            twist = rot.signed_angle(n3, np.broadcast_to(side * swing, k.shape), perpendicular)
            candidates.append(rot.wrap_into(np.stack([twist, side * bend], axis=1), lower[2:], upper[2:]))
        take_second = (rot.violation(candidates[1], lower[2:], upper[2:])
                       < rot.violation(candidates[0], lower[2:], upper[2:]) - 1e-9)
        return np.where(take_second, candidates[1][:, 0], candidates[0][:, 0]), np.where(take_second, -1.0, 1.0)


def swing_onto(n1, n2, c: np.ndarray, h: np.ndarray, near: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angles (a, b) with R_n1(a) R_n2(b) c = h (n1 perpendicular to n2; c, h unit (N, 3)), the b
    closest to ``near``.  n1 . h = n1 . R_n2(b) c = A cos b + B sin b fixes b; then a turns into h."""
    big_a, big_b = c @ n1, rot.cross(n2, c) @ n1
    phase, reach = np.arctan2(big_b, big_a), np.hypot(big_a, big_b)
    spread = np.arccos(np.clip((h @ n1) / np.maximum(reach, 1e-12), -1.0, 1.0))
    options = np.stack([phase + spread, phase - spread], axis=1)
    options = near[:, None] + np.mod(options - near[:, None] + np.pi, rot.TWO_PI) - np.pi
    b = np.where(np.abs(options[:, 0] - near) <= np.abs(options[:, 1] - near), options[:, 0], options[:, 1])
    a = rot.signed_angle(n1, rot.rotate(n2, b, c), h)
    return a, b


def limb_directions(chain: Chain, angles: np.ndarray):
    """COMAN's proximal and distal bone directions (parent frame) for (N, 4) limb angles,
    and the four joint axes in the parent frame (for the Jacobian)."""
    n1, n2, n3, hinge = (j.axis for j in chain.joints)
    s, l, t, e = angles.T

    def to_parent(v):          # R1 R2 v (v already turned by the twist R3), innermost first
        return rot.rotate(n1, s, rot.rotate(n2, l, v))

    bone_proximal, bone_distal = chain.bones
    proximal = to_parent(rot.rotate_fixed(n3, t, bone_proximal))
    distal = to_parent(rot.rotate(n3, t, rot.rotate_fixed(hinge, e, bone_distal)))
    axes = (np.broadcast_to(n1, proximal.shape), rot.rotate_fixed(n1, s, n2),
            rot.rotate(n1, s, rot.rotate_fixed(n2, l, n3)), to_parent(rot.rotate_fixed(n3, t, hinge)))
    return proximal, distal, axes


def fit_limb(chain: Chain, start: np.ndarray, proximal_dir: np.ndarray, distal_dir: np.ndarray,
             lower: np.ndarray, upper: np.ndarray, params: dict) -> np.ndarray:
    """Limb angles within [lower, upper] whose segment directions best match the human's.

    Minimises w_p |d_p(q) - h_p|^2 + w_d |d_d(q) - h_d|^2 by projected, damped
    Gauss-Newton from ``start``, vectorised over frames.  The Jacobian is
    analytic: a joint turning about axis a (parent frame) moves a direction d
    at a x d.  A variable on a bound that descent pushes outward is frozen.
    """
    w_prox, w_dist = (float(w) for w in params["limb_fit_weights"])
    q = np.clip(start, lower, upper)
    active = np.arange(len(q))                 # frames still moving
    damping, converged = 1e-4, 1e-7
    for _ in range(int(params["limb_fit_iterations"])):
        if not len(active):
            break
        qa = q[active]
        proximal, distal, axes = limb_directions(chain, qa)
        r = np.concatenate([w_prox * (proximal - proximal_dir[active]), w_dist * (distal - distal_dir[active])],
                           axis=1)[..., None]
        columns = []
        for k, axis in enumerate(axes):
            moves_proximal = rot.cross(axis, proximal) if k < 3 else np.zeros_like(proximal)
            columns.append(np.concatenate([w_prox * moves_proximal, w_dist * rot.cross(axis, distal)], axis=1))
        jac = np.stack(columns, axis=2)                                   # (M, 6, 4)
        # a variable on a bound stays there when the descent direction -J^T r points outward
        descent = -(np.swapaxes(jac, 1, 2) @ r)[..., 0]
        free = ~(((qa <= lower + 1e-12) & (descent < 0)) | ((qa >= upper - 1e-12) & (descent > 0)))
        jf = jac * free[:, None, :]
        jt = np.swapaxes(jf, 1, 2)
        step = -np.linalg.solve(jt @ jf + damping * np.eye(4), jt @ r)[..., 0]
        moved = np.clip(qa + step * free, lower, upper)
        q[active] = moved
        active = active[np.abs(moved - qa).max(axis=1) > converged]
    return q


# ---------------------------------------------------------------------- reading
def load_map(path: Path = MAP_PATH) -> dict:
    """Read and check the joint map file."""
    path = Path(path)
    try:
        spec = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read the joint map: {exc}", file=path) from None
    if not isinstance(spec, dict) or "chains" not in spec or "joints" not in spec:
        raise ConfigError("the joint map needs 'chains' and 'joints'", file=path)
    listed = []
    for name, chain in spec["chains"].items():
        if chain.get("kind") not in CHAIN_KINDS:
            raise ConfigError(f"chain '{name}': kind must be one of {CHAIN_KINDS}", file=path)
        need = {"rotation3": 3, "rotation2": 2, "limb": 4}[chain["kind"]]
        if len(chain.get("coman_joints", [])) != need:
            raise ConfigError(f"chain '{name}' ({chain['kind']}) needs {need} COMAN joints", file=path)
        listed += chain["coman_joints"]
    for name, joint in spec["joints"].items():
        for key in ("chain", "sign", "offset", "why"):
            if key not in joint:
                raise ConfigError(f"joint '{name}' lacks '{key}'", file=path)
        if joint["sign"] not in (1, -1):
            raise ConfigError(f"joint '{name}': sign must be 1 or -1", file=path)
    if sorted(listed) != sorted(spec["joints"]):
        raise ConfigError("every COMAN joint must belong to exactly one chain", file=path)
    return spec


def bones_from_model(robot, spec: dict) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per limb chain the unit directions of COMAN's proximal and distal bones at q = 0, between
    the joints or frames the map names (``bones: {proximal: [a, b], distal: [b, c]}``)."""
    import pinocchio as pin
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))

    def position(name):
        if model.existJointName(name):
            return data.oMi[model.getJointId(name)].translation
        if model.existFrame(name):
            return data.oMf[model.getFrameId(name)].translation
        raise ConfigError(f"the joint map names '{name}', which COMAN does not have", file=MAP_PATH)

    bones = {}
    for name, chain in spec["chains"].items():
        if chain["kind"] != "limb":
            continue
        pair = []
        for key in ("proximal", "distal"):
            start, end = chain["bones"][key]
            v = position(end) - position(start)     # the pelvis frame = every link frame at q = 0
            pair.append(v / np.linalg.norm(v))
        bones[name] = tuple(pair)
    return bones


def joint_axes_from_model(robot) -> dict[str, JointAxis]:
    """Axis (parent link frame) and limits of every revolute joint of the Pinocchio model."""
    import pinocchio as pin
    model = robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    axes = {}
    for i, name in enumerate(robot.joint_names):
        jid = model.getJointId(name)
        if not np.allclose(model.jointPlacements[jid].rotation, np.eye(3), atol=1e-9):
            # the map's alignment rotations assume COMAN's zero has every link aligned
            raise ConfigError(f"joint {name} has a rotated origin; the joint map assumes rpy 0",
                              file=getattr(robot, "urdf_path", None))
        subspace = np.asarray(data.joints[jid].S).reshape(-1)
        axes[name] = JointAxis(name, subspace[3:6] / np.linalg.norm(subspace[3:6]),
                               float(robot.lower[i]), float(robot.upper[i]))
    return axes
