"""Write a robot model back in the format it came from, with new inertial parameters.

Used by ``fit-model``: URDF in, URDF out; DH TOML in, DH TOML out. Only the
inertial parameters, the payload and the rotor inertia change; everything
else in the file (kinematics, limits, names, comments in URDF) is kept.
"""

from __future__ import annotations

import copy
import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from arcollide._fileio import atomic_path, write_toml
from arcollide.errors import RobotError
from arcollide.robot.model import Inertial, RobotModel
from arcollide.robot.parameters import body_parameters, inertial_from_parameters


def _fmt(x: float) -> float:
    return float(f"{float(x):.10g}")


def _inertial_table(inertial: Inertial) -> dict[str, Any]:
    return {
        "mass": _fmt(inertial.mass),
        "com": [_fmt(v) for v in inertial.com],
        "inertia": [_fmt(v) for v in inertial.inertia_vector()],
    }


def _without(body: Inertial, part: Inertial) -> Inertial:
    """``body`` minus a rigidly attached ``part`` (both in the same frame)."""
    return inertial_from_parameters(body_parameters(body) - body_parameters(part))


def write_model(
    nominal: RobotModel,
    links: list[Inertial],
    rotor_inertia: np.ndarray,
    payload: Inertial,
    path: str | Path,
    provenance: dict[str, Any],
) -> Path:
    """Write ``nominal`` with new link inertials, rotor inertia and flange payload.

    Parameters
    ----------
    nominal : RobotModel
        The model as loaded (its file is the template).
    links : list of Inertial
        New inertial parameters per link, in the model's link frames.
    rotor_inertia : ndarray, shape (n,)
        Motor-side rotor inertia in kg m^2.
    payload : Inertial
        Payload in the flange frame (mass 0 for none).
    path : str or Path
        Output file; its suffix must match the nominal format.
    provenance : dict
        Facts to record (inputs, hashes, toolkit version, fit summary).
    """
    path = Path(path)
    if nominal.source_format == "dh-toml":
        check_model_output(nominal.source, path)
        return _write_toml(nominal, links, rotor_inertia, payload, path, provenance)
    if nominal.source_format == "urdf":
        check_model_output(nominal.source, path)
        return _write_urdf(nominal, links, rotor_inertia, payload, path, provenance)
    raise RobotError(f"{nominal.where}: cannot write a model of format {nominal.source_format!r}")


OUTPUT_SUFFIXES = {".toml": (".toml",), ".urdf": (".urdf", ".xml"), ".xml": (".urdf", ".xml")}
"""Suffix of a nominal model file -> the suffixes a model written from it may have (its own format)."""


def check_model_output(nominal_path, out_path, shown=None) -> None:
    """RobotError unless ``out_path`` has a suffix of the nominal model's format (a model is written in
    the format it was read from).

    ``shown``: the path to name in the message (default ``out_path``; a caller writing to a temporary
    file names the user's).
    """
    allowed = OUTPUT_SUFFIXES.get(Path(_name(nominal_path)).suffix.lower())
    if allowed is None or Path(_name(out_path)).suffix.lower() in allowed:
        return
    kind = "a TOML file" if allowed == (".toml",) else "a URDF"
    raise RobotError(f"{shown if shown is not None else _name(out_path)}: the model came from {kind} "
                     f"({_name(nominal_path)}), so the output must be {allowed[0]}")


def _name(path) -> str:
    return os.fspath(path) if isinstance(path, os.PathLike) else str(path)


def _write_toml(nominal, links, rotor_inertia, payload, path, provenance) -> Path:
    doc = copy.deepcopy(nominal.metadata["document"])
    frames = nominal.metadata["dh_frames"]
    old_payload = nominal.metadata.get("payload")
    links = list(links)
    if old_payload is not None:
        # The loaded last link holds the file's payload; keep it in [payload].
        links[-1] = _without(links[-1], old_payload.transformed(nominal.tool))
        payload = old_payload.combined(payload) if payload.mass > 0 else old_payload
    for row, link, frame, rotor in zip(doc["joints"], links, frames, rotor_inertia):
        in_dh = link.transformed(np.linalg.inv(frame))
        row.update(_inertial_table(in_dh))
        row["rotor_inertia"] = _fmt(rotor)
    if payload.mass > 0:
        doc["payload"] = _inertial_table(payload)
    else:
        doc.pop("payload", None)
    doc["provenance"] = provenance
    return write_toml(path, doc)


def _write_urdf(nominal, links, rotor_inertia, payload, path, provenance) -> Path:
    source = nominal.source
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    tree = ET.parse(source, parser=parser)
    root = tree.getroot()
    by_name = {el.get("name"): el for el in root.findall("link")}
    joints_xml = {el.get("name"): el for el in root.findall("joint")}
    chain_links = {j.link_name for j in nominal.joints}
    # Links fixed (directly or through other fixed links) to a moving link were
    # merged into it on loading: their mass now lives in the moving link.
    merged, frontier = set(), set(chain_links)
    while frontier:
        found = set()
        for jel in joints_xml.values():
            if jel.get("type") == "fixed" and jel.find("parent").get("link") in frontier:
                child = jel.find("child").get("link")
                if child not in chain_links and child not in merged:
                    found.add(child)
        merged |= found
        frontier = found
    for child in merged:
        for inert in by_name[child].findall("inertial"):
            by_name[child].remove(inert)
    for joint, link in zip(nominal.joints, links):
        el = by_name[joint.link_name]
        for inert in el.findall("inertial"):
            el.remove(inert)
        el.append(_urdf_inertial(link))
    if payload.mass > 0:
        last = nominal.joints[-1].link_name
        name = "arcollide_payload"
        if name in by_name:
            root.remove(by_name[name])
            root.remove(joints_xml[f"{name}_joint"])
        joint_el = ET.SubElement(root, "joint", name=f"{name}_joint", type="fixed")
        ET.SubElement(joint_el, "parent", link=last)
        ET.SubElement(joint_el, "child", link=name)
        ET.SubElement(joint_el, "origin", xyz=_vec(nominal.tool[:3, 3]), rpy=_vec(_rpy(nominal.tool[:3, :3])))
        link_el = ET.SubElement(root, "link", name=name)
        link_el.append(_urdf_inertial(payload))
    ext = root.find("arcollide")
    if ext is None:
        ext = ET.SubElement(root, "arcollide")
    drives = {d.get("joint"): d for d in ext.findall("drive")}
    for joint, rotor in zip(nominal.joints, rotor_inertia):
        d = drives.get(joint.name)
        if d is None:
            d = ET.SubElement(ext, "drive", joint=joint.name)
        d.set("rotor_inertia", f"{float(rotor):.10g}")
        d.set("gear_ratio", f"{joint.gear_ratio:.10g}")
        if joint.torque_constant:
            d.set("torque_constant", f"{joint.torque_constant:.10g}")
    root.insert(0, ET.Comment(" arcollide fit-model provenance: " + repr(provenance).replace("--", "- -") + " "))
    ET.indent(tree)
    with atomic_path(path) as tmp:
        tree.write(tmp, encoding="utf-8", xml_declaration=True)
    return path


def _vec(v) -> str:
    return " ".join(f"{float(x):.10g}" for x in v)


def _rpy(rot: np.ndarray) -> np.ndarray:
    """URDF roll, pitch, yaw of a rotation matrix (R = Rz(y) Ry(p) Rx(r))."""
    pitch = np.arcsin(-np.clip(rot[2, 0], -1.0, 1.0))
    if abs(np.cos(pitch)) > 1e-9:
        roll = np.arctan2(rot[2, 1], rot[2, 2])
        yaw = np.arctan2(rot[1, 0], rot[0, 0])
    else:
        roll, yaw = np.arctan2(-rot[1, 2], rot[1, 1]), 0.0
    return np.array([roll, pitch, yaw])


def _urdf_inertial(inertial: Inertial) -> ET.Element:
    el = ET.Element("inertial")
    ET.SubElement(el, "origin", xyz=_vec(inertial.com), rpy="0 0 0")
    ET.SubElement(el, "mass", value=f"{inertial.mass:.10g}")
    i = inertial.inertia
    ET.SubElement(
        el, "inertia",
        ixx=f"{i[0, 0]:.10g}", ixy=f"{i[0, 1]:.10g}", ixz=f"{i[0, 2]:.10g}",
        iyy=f"{i[1, 1]:.10g}", iyz=f"{i[1, 2]:.10g}", izz=f"{i[2, 2]:.10g}",
    )
    return el
