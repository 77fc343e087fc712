"""Robot models from URDF, parsed with yourdfpy.

The serial chain runs from ``base`` (default: the root link) to ``tip``
(default: the only leaf reached through movable joints). Fixed joints along
the chain are folded into the next joint's origin, and links attached by
fixed joints to a moving link are merged into its inertial parameters.
Revolute and continuous joints are supported; a prismatic or floating joint
in the chain is an error.

URDF has no standard place for drive data, so it is read from an optional
top-level extension element that other URDF tools ignore::

    <arcollide>
      <drive joint="shoulder_pan_joint" rotor_inertia="6.5e-5" gear_ratio="101"
             torque_constant="0.11"/>
    </arcollide>

(rotor inertia in kg m^2 on the motor side, torque constant in N m/A).
``<transmission>`` elements' ``mechanicalReduction`` also give gear ratios.
"""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from arcollide._storage import source_of
from arcollide.errors import RobotError
from arcollide.robot.model import Inertial, Joint, RobotModel

_MOVABLE = ("revolute", "continuous")


def _drive_data(path: Path) -> dict[str, dict[str, float]]:
    """Per joint name: gear_ratio, rotor_inertia, torque_constant from the XML."""
    with source_of(path) as src:
        root = ET.parse(src).getroot()
    out: dict[str, dict[str, float]] = {}
    for trans in root.iter("transmission"):
        joint = trans.find("joint")
        red = trans.find(".//mechanicalReduction")
        if joint is not None and red is not None and red.text:
            out.setdefault(joint.get("name", ""), {})["gear_ratio"] = float(red.text)
    for drive in root.iter("drive"):
        name = drive.get("joint")
        if not name:
            raise RobotError(f"{path}: <drive> without a joint attribute")
        for key in ("rotor_inertia", "gear_ratio", "torque_constant"):
            if drive.get(key) is not None:
                try:
                    out.setdefault(name, {})[key] = float(drive.get(key))
                except ValueError:
                    raise RobotError(f"{path}: <drive joint='{name}'> {key} is not a number") from None
    return out


def load_urdf(path: Path, base: str | None = None, tip: str | None = None) -> RobotModel:
    """Load the serial chain ``base`` -> ``tip`` of a URDF file.

    Parameters
    ----------
    path : Path
        URDF file.
    base, tip : str, optional
        Link names bounding the chain where the tree is ambiguous.
    """
    import yourdfpy  # deferred: it pulls in trimesh, which is slow to import

    # yourdfpy logs parse trouble itself (several lines on stderr); the error
    # below is the one line the user gets.
    logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)
    try:
        with source_of(path) as src:
            urdf = yourdfpy.URDF.load(
                str(src) if isinstance(src, Path) else src, build_scene_graph=False, load_meshes=False,
                build_collision_scene_graph=False, load_collision_meshes=False,
            )
        drive = _drive_data(path)
    except RobotError:
        raise
    except Exception as err:  # yourdfpy/lxml raise many types for a broken file
        raise RobotError(f"Could not read URDF {path}: {err}") from None
    robot = urdf.robot
    links = {link.name: link for link in robot.links}
    children: dict[str, list] = {}
    parent_joint = {}
    for joint in robot.joints:
        children.setdefault(joint.parent, []).append(joint)
        parent_joint[joint.child] = joint
    roots = [name for name in links if name not in parent_joint]
    if base is None:
        if len(roots) != 1:
            raise RobotError(f"{path}: cannot tell the base link among {roots}; pass --base LINK")
        base = roots[0]
    if base not in links:
        raise RobotError(f"{path}: base link '{base}' not in the URDF (links: {sorted(links)})")

    def movable_below(link: str) -> int:
        return sum((j.type in _MOVABLE) + movable_below(j.child) for j in children.get(link, []))

    if tip is None:
        tip = base
        while True:
            moving = [j for j in children.get(tip, []) if j.type in _MOVABLE or movable_below(j.child)]
            if not moving:
                break
            if len(moving) > 1:
                raise RobotError(
                    f"{path}: the chain branches at link '{tip}' into "
                    f"{[j.child for j in moving]}; pass --tip LINK (the arm's last link, flange or tool frame)"
                )
            tip = moving[0].child
        # Carry on through a single line of fixed joints (flange, tool0) so the
        # flange pose becomes the model's tool frame.
        while len(children.get(tip, [])) == 1 and children[tip][0].type == "fixed":
            tip = children[tip][0].child
    if tip not in links:
        raise RobotError(f"{path}: tip link '{tip}' not in the URDF (links: {sorted(links)})")
    chain = []
    link = tip
    while link != base:
        if link not in parent_joint:
            raise RobotError(f"{path}: link '{tip}' is not below base link '{base}'")
        joint = parent_joint[link]
        chain.append(joint)
        link = joint.parent
    chain.reverse()

    def inertial_of(name: str) -> Inertial:
        inertial = links[name].inertial
        if inertial is None or inertial.mass is None:
            return Inertial(0.0, np.zeros(3), np.zeros((3, 3)))
        origin = inertial.origin if inertial.origin is not None else np.eye(4)
        body = Inertial(float(inertial.mass), np.zeros(3), np.asarray(inertial.inertia, dtype=float))
        return body.transformed(origin)

    def fixed_subtree(name: str, exclude: str | None) -> Inertial:
        """Inertial of a link plus everything fixed to it, in its frame."""
        total = inertial_of(name)
        for j in children.get(name, []):
            if j.type == "fixed" and j.child != exclude:
                sub = fixed_subtree(j.child, None).transformed(
                    j.origin if j.origin is not None else np.eye(4)
                )
                total = total.combined(sub)
        return total

    joints: list[Joint] = []
    pending = np.eye(4)  # fixed transforms since the last moving link
    base_pose = np.eye(4)
    for k, j in enumerate(chain):
        origin = j.origin if j.origin is not None else np.eye(4)
        if j.type == "fixed":
            pending = pending @ origin
            continue
        if j.type not in _MOVABLE:
            raise RobotError(f"{path}: joint '{j.name}' is {j.type}; only revolute chains are supported")
        if not joints:
            base_pose, pending = pending, np.eye(4)
        next_in_chain = chain[k + 1].child if k + 1 < len(chain) else None
        inertial = fixed_subtree(j.child, next_in_chain)
        # Fixed links further down the chain before the next moving joint: merge them too.
        offset = np.eye(4)
        for later in chain[k + 1:]:
            if later.type != "fixed":
                break
            offset = offset @ (later.origin if later.origin is not None else np.eye(4))
            after = chain.index(later) + 1
            nxt = chain[after].child if after < len(chain) else None
            inertial = inertial.combined(fixed_subtree(later.child, nxt).transformed(offset))
        lim = j.limit
        data = drive.get(j.name, {})
        is_cont = j.type == "continuous"
        joints.append(
            Joint(
                name=j.name,
                origin=pending @ origin,
                axis=j.axis if j.axis is not None else (1.0, 0.0, 0.0),
                link=inertial,
                link_name=j.child,
                rotor_inertia=data.get("rotor_inertia", 0.0),
                gear_ratio=data.get("gear_ratio", 1.0),
                torque_constant=data.get("torque_constant", 0.0),
                q_min=-math.inf if is_cont or lim is None or lim.lower is None else float(lim.lower),
                q_max=math.inf if is_cont or lim is None or lim.upper is None else float(lim.upper),
                dq_max=math.inf if lim is None or not lim.velocity else float(lim.velocity),
                tau_max=math.inf if lim is None or not lim.effort else float(lim.effort),
            )
        )
        pending = np.eye(4)
    if not joints:
        raise RobotError(f"{path}: no revolute joint between '{base}' and '{tip}'")
    unknown = sorted(set(drive) - {j.name for j in joints})
    if unknown:
        raise RobotError(f"{path}: <drive> names joints {unknown} that are not in the chain")
    return RobotModel(
        name=robot.name or path.stem, joints=tuple(joints), base=base_pose, tool=pending,
        source=path, source_format="urdf", metadata={"base": base, "tip": tip},
    )
