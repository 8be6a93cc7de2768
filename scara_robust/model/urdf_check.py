"""Checking a URDF tree before Pinocchio sees it.

Pinocchio's URDF parser trusts its input: a cycle in the tree crashes the process, a ``NaN`` in an
inertia silently drops the whole ``<inertial>`` (the link keeps its mass and loses its rotational
inertia), and impossible inertias load fine. :func:`check_urdf_tree` refuses all of these with
a message naming the link or joint and the valid range, so that only a tree that is a tree, with
finite, physically consistent numbers, reaches Pinocchio.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import URDFError

__all__ = ["PhysicalLimits", "check_urdf_tree", "float_attr", "vector_attr"]


@dataclass(frozen=True)
class PhysicalLimits:
    """Largest numbers a URDF may hold; beyond them the file is refused as physically absurd.

    Attributes
    ----------
    max_mass_kg
        Largest link mass [kg] (default 1e4: ten tonnes).
    max_inertia_kg_m2
        Largest entry of a link's rotational inertia [kg m^2].
    max_length_m
        Largest offset of a joint origin or a centre of mass [m].
    max_damping
        Largest viscous damping [N m s/rad or N s/m].
    """

    max_mass_kg: float = 1e4
    max_inertia_kg_m2: float = 1e4
    max_length_m: float = 1e3
    max_damping: float = 1e6


def float_attr(el: ET.Element | None, attr: str, default: float | None, what: str) -> float:
    """A finite number from attribute ``attr`` of ``el`` (``default`` when absent).

    Raises
    ------
    URDFError
        The attribute is missing without a default, not a number, or not finite.
    """
    raw = None if el is None else el.get(attr)
    if raw is None:
        if default is None:
            raise URDFError(f"{what}: attribute {attr} is missing; URDF requires it.")
        return default
    try:
        value = float(raw)
    except ValueError:
        raise URDFError(f"{what}: attribute {attr}='{raw:.40}' is not a number.") from None
    if not math.isfinite(value):
        raise URDFError(f"{what}: attribute {attr}='{raw:.40}' is not finite.")
    return value


def vector_attr(
    el: ET.Element | None, attr: str, default: Sequence[float], what: str
) -> NDArray[np.float64]:
    """A finite 3-vector from a space-separated attribute (``default`` when absent)."""
    raw = None if el is None else el.get(attr)
    if raw is None:
        return np.array(default, dtype=float)
    try:
        vec = np.array([float(x) for x in raw.split()], dtype=float)
    except ValueError:
        raise URDFError(f"{what}: {attr}='{raw:.60}' is not three numbers.") from None
    if vec.shape != (3,) or not np.all(np.isfinite(vec)):
        raise URDFError(f"{what}: {attr}='{raw:.60}' is not three finite numbers.")
    return vec


def _check_origin(el: ET.Element | None, what: str, limits: PhysicalLimits) -> None:
    if el is None:
        return
    xyz = vector_attr(el, "xyz", (0, 0, 0), what)
    vector_attr(el, "rpy", (0, 0, 0), what)
    if np.abs(xyz).max() > limits.max_length_m:
        raise URDFError(
            f"{what}: origin xyz {xyz.tolist()} is beyond {limits.max_length_m:g} m; the valid "
            f"range is |x|, |y|, |z| <= {limits.max_length_m:g} m."
        )


def _inertia_matrix(el: ET.Element, what: str) -> NDArray[np.float64]:
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    v = {k: float_attr(el, k, None, what) for k in keys}
    return np.array(
        [
            [v["ixx"], v["ixy"], v["ixz"]],
            [v["ixy"], v["iyy"], v["iyz"]],
            [v["ixz"], v["iyz"], v["izz"]],
        ]
    )


def _check_inertial(link: ET.Element, name: str, limits: PhysicalLimits) -> None:
    inertials = link.findall("inertial")
    if len(inertials) > 1:
        raise URDFError(f"link '{name}' has {len(inertials)} <inertial> elements; keep one.")
    if not inertials:
        return
    inertial = inertials[0]
    what = f"link '{name}' <inertial>"
    mass_el = inertial.find("mass")
    if mass_el is None:
        raise URDFError(f"{what} has no <mass value=...>; add it or remove the <inertial>.")
    mass = float_attr(mass_el, "value", None, f"{what} <mass>")
    if not 0 <= mass <= limits.max_mass_kg:
        raise URDFError(
            f"link '{name}' has mass {mass:g} kg; the valid range is [0, "
            f"{limits.max_mass_kg:g}] kg."
        )
    _check_origin(inertial.find("origin"), what, limits)
    inertia_el = inertial.find("inertia")
    if inertia_el is None:
        raise URDFError(
            f"{what} has no <inertia>; Pinocchio would drop the whole <inertial>. Add "
            '<inertia ixx="..." ixy="0" ixz="0" iyy="..." iyz="0" izz="..."/>.'
        )
    inertia = _inertia_matrix(inertia_el, f"{what} <inertia>")
    big = float(np.abs(inertia).max())
    if big > limits.max_inertia_kg_m2:
        raise URDFError(
            f"link '{name}' has an inertia entry of {big:g} kg m^2; the valid range is "
            f"|I| <= {limits.max_inertia_kg_m2:g} kg m^2."
        )
    principal = np.linalg.eigvalsh(inertia)
    tol = 1e-9 * max(big, 1e-300)
    if principal.min() < -tol:
        raise URDFError(
            f"link '{name}' has an inertia that is not positive semi-definite (principal "
            f"moments {np.round(principal, 12).tolist()} kg m^2); a rigid body's are >= 0."
        )
    a, b, c = principal  # ascending
    if a + b < c - tol:
        raise URDFError(
            f"link '{name}' has principal moments {a:g}, {b:g}, {c:g} kg m^2, which violate the "
            f"triangle inequality of a rigid body ({a:g} + {b:g} < {c:g}); check ixx, iyy, izz."
        )


def _check_names(elements: list[ET.Element], kind: str) -> list[str]:
    names = []
    for el in elements:
        name = el.get("name")
        if not name:
            raise URDFError(f"a <{kind}> element has no name; every {kind} needs one.")
        names.append(name)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise URDFError(f"{kind} name(s) {dup} appear more than once; names must be unique.")
    return names


def _edges(root: ET.Element, links: list[str]) -> list[tuple[str, str, str]]:
    """``(joint, parent link, child link)`` of every joint, between existing, distinct links."""
    edges = []
    for joint in root.findall("joint"):
        name = joint.get("name", "?")
        ends = []
        for tag in ("parent", "child"):
            el = joint.find(tag)
            link = None if el is None else el.get("link")
            if not link:
                raise URDFError(f"joint '{name}' has no <{tag} link=...>; add it.")
            if link not in links:
                raise URDFError(f"joint '{name}' names {tag} link '{link}', which does not exist.")
            ends.append(link)
        if ends[0] == ends[1]:
            raise URDFError(f"joint '{name}' connects link '{ends[1]}' to itself.")
        edges.append((name, ends[0], ends[1]))
    return edges


def _is_ancestor(link: str, of: str, parent_link: dict[str, str]) -> bool:
    seen = set()
    while of in parent_link and of not in seen:
        seen.add(of)
        of = parent_link[of]
        if of == link:
            return True
    return False


def _check_topology(root: ET.Element, links: list[str], source: str) -> None:
    """One parent per link, one root, no cycle, every joint between existing links."""
    edges = _edges(root, links)
    parent_of: dict[str, str] = {}  # child link -> its first parent joint
    parent_link: dict[str, str] = {}  # child link -> the parent link of that joint
    for name, parent, child in edges:
        parent_of.setdefault(child, name)
        parent_link.setdefault(child, parent)
    for name, parent, child in edges:
        if parent_of[child] == name:
            continue
        if _is_ancestor(child, parent, parent_link) or parent == child:
            raise URDFError(
                f"joint '{name}' closes a cycle: it makes link '{child}' (already the child of "
                f"joint '{parent_of[child]}') a child of its own descendant '{parent}'. A URDF is "
                "a tree; remove the joint that closes the loop."
            )
        raise URDFError(
            f"link '{child}' has two parents: joints '{parent_of[child]}' and '{name}'. A URDF is "
            "a tree: every link has at most one parent joint."
        )
    children: dict[str, list[str]] = {}
    for _, parent, child in edges:
        children.setdefault(parent, []).append(child)
    roots = [lk for lk in links if lk not in parent_of]
    if len(roots) != 1:
        detail = "none" if not roots else ", ".join(f"'{r}'" for r in roots[:5])
        raise URDFError(
            f"URDF '{source}' must have exactly one root link (a link no joint points to); it has "
            f"{len(roots)} ({detail}). "
            + ("The joints form a cycle." if not roots else "Connect the links with joints.")
        )
    seen = {roots[0]}
    stack = [roots[0]]
    while stack:
        for child in children.get(stack.pop(), []):
            if child not in seen:
                seen.add(child)
                stack.append(child)
    loose = [lk for lk in links if lk not in seen]
    if loose:
        raise URDFError(
            f"links {loose[:5]} of '{source}' are not reachable from the root link '{roots[0]}': "
            "their joints form a cycle. A URDF is a tree; remove the joint that closes the loop."
        )


def check_urdf_tree(root: ET.Element, source: str, limits: PhysicalLimits | None = None) -> None:
    """Refuse a URDF tree Pinocchio would crash on, misread or accept with absurd numbers.

    Checks: unique link and joint names; every joint between two existing, distinct links; one
    parent per link, one root, no cycle; every ``<inertial>`` complete (mass and all six inertia
    entries), finite, within ``limits``, positive semi-definite and satisfying the triangle
    inequalities; joint origins finite and within ``limits``.

    Raises
    ------
    URDFError
        Naming the link or joint, and the valid range where there is one.
    """
    limits = PhysicalLimits() if limits is None else limits
    link_els = root.findall("link")
    joint_els = root.findall("joint")
    links = _check_names(link_els, "link")
    _check_names(joint_els, "joint")
    if not links:
        raise URDFError(f"URDF '{source}' has no <link>; a robot needs at least one.")
    _check_topology(root, links, source)
    for link, name in zip(link_els, links, strict=True):
        _check_inertial(link, name, limits)
    for joint in joint_els:
        _check_origin(joint.find("origin"), f"joint '{joint.get('name')}'", limits)
