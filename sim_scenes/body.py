"""The shared human body model (``body.xml``) and the MJCF editing that puts it in a scene.

Scenes never copy the body: they load it with :func:`load_body`, edit the tree in code
(:func:`set_noise_length`, extra geoms and sites such as the skier's skis) and combine it with
their own environment MJCF through :func:`merge`.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from pathlib import Path

from geotrack.errors import GeoTrackError

__all__ = [
    "BODY_XML_PATH",
    "BODY_NAMES",
    "FOOT_SITES",
    "NOISE_LENGTH_PER_REPEAT",
    "load_body",
    "body_xml",
    "set_noise_length",
    "merge",
    "to_string",
    "parse",
]

BODY_XML_PATH = Path(__file__).with_name("body.xml")

BODY_NAMES = (
    "pelvis",
    "torso",
    "head",
    "upper_arm_l",
    "lower_arm_l",
    "hand_l",
    "upper_arm_r",
    "lower_arm_r",
    "hand_r",
    "thigh_l",
    "shank_l",
    "foot_l",
    "thigh_r",
    "shank_r",
    "foot_r",
)

#: The heel and toe sites of both soles (body.xml), the feet's contact points in the
#: scenes where feet are planted (door-full, lift, walk).
FOOT_SITES = ("heel_l", "toe_l", "heel_r", "toe_r")

# Image correlation length (half-width at autocorrelation 0.5) of the body's noise texture
# is ~0.045 m / texrepeat: measured on the 64-texel textures of body.xml rendered at
# 165 px/m (640x480, fovy 40, 4 m), 1.8-2.1 px at texrepeat 4 (torso, limbs, head, hand).
NOISE_LENGTH_PER_REPEAT = 0.045


def parse(xml: str, what: str = "xml") -> ET.Element:
    """Parse an MJCF string; a malformed one raises GeoTrackError naming ``what``."""
    if not isinstance(xml, str):
        raise GeoTrackError(f"{what} must be an MJCF string; got {type(xml).__name__}")
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as err:
        raise GeoTrackError(f"{what} is not well-formed XML ({err}); pass an MJCF string") from err
    if root.tag != "mujoco":
        raise GeoTrackError(f"{what} must have a <mujoco> root element; got <{root.tag}>")
    return root


def to_string(root: ET.Element) -> str:
    """Serialise an MJCF tree."""
    return ET.tostring(root, encoding="unicode")


def load_body() -> ET.Element:
    """A fresh, editable tree of ``body.xml``."""
    return ET.parse(BODY_XML_PATH).getroot()


def set_noise_length(root: ET.Element, metres: float) -> ET.Element:
    """Set every body material's noise correlation length, metres (in place; returns root).

    For a camera seeing the body at ``s`` px/m, ``metres = c / s`` gives an image
    correlation length of ``c`` px (docs/facts.md: 1.5-3.5 px tracks best).
    """
    if not (metres > 0):
        raise GeoTrackError(f"noise length must be > 0 metres; got {metres!r}")
    rep = NOISE_LENGTH_PER_REPEAT / metres
    for mat in root.iter("material"):
        if mat.get("texture") and mat.get("texuniform") == "true":
            mat.set("texrepeat", f"{rep:.6g} {rep:.6g}")
    return root


def body_xml(*, noise_length: float | None = None) -> str:
    """The body model as a self-contained MJCF string, optionally with a noise length (m)."""
    root = load_body()
    if noise_length is not None:
        set_noise_length(root, noise_length)
    return to_string(root)


def _names(root: ET.Element) -> set[tuple[str, str]]:
    return {(el.tag, el.get("name")) for el in root.iter() if el.get("name")}


def merge(scene: ET.Element, body: ET.Element) -> ET.Element:
    """The scene MJCF with the body's assets and world-body children added.

    Both trees are left untouched; the result is a new tree. The two must agree on the
    compiler's angle unit and must not share element names (else GeoTrackError).
    """
    scene = copy.deepcopy(scene)
    body = copy.deepcopy(body)
    s_comp, b_comp = scene.find("compiler"), body.find("compiler")
    s_angle = "degree" if s_comp is None else s_comp.get("angle", "degree")
    b_angle = "degree" if b_comp is None else b_comp.get("angle", "degree")
    if s_angle != b_angle:
        raise GeoTrackError(
            f"scene MJCF uses <compiler angle={s_angle!r}> but the body uses {b_angle!r}; "
            f"write the scene in {b_angle}s"
        )
    clash = sorted(n for _, n in _names(scene) & _names(body))
    if clash:
        raise GeoTrackError(f"scene MJCF reuses body element names {clash}; rename them")
    if body.find("default") is not None:
        raise GeoTrackError("the body MJCF must not use <default> classes (they do not merge)")
    if b_comp is not None:
        if s_comp is None:
            scene.insert(0, b_comp)
        else:
            for key, value in b_comp.attrib.items():
                s_comp.attrib.setdefault(key, value)
    for tag in ("asset", "worldbody", "contact", "equality", "tendon", "sensor"):
        part = body.find(tag)
        if part is None:
            continue
        target = scene.find(tag)
        if target is None:
            target = ET.SubElement(scene, tag)
        target.extend(list(part))
    return scene
