"""The ISMCR 2018 paper's case, ``sr60-ismcr2018``, in one place.

Everything the paper fixes (robot, Table 1, weights, simulation set-up) lives here and nowhere
else; ``docs/paper.md`` gives the transcription and the interpretation used. :func:`sr60_case`
gathers it into a :class:`~scara_robust.cases.base.Case`, chosen whenever the URDF's *content*
is the bundled SR 60 (:func:`is_sr60_robot`: comments, whitespace and the spelling of numbers do
not matter; where the file lives does not either).

Transfer functions are stored as ``(num, den)`` coefficient tuples, highest power first, one
entry per joint.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import control
import numpy as np

from ..cover import CoverComparison, CoverResult, compare_weights
from ..errors import ParameterError, URDFError
from ..lti.tf import TFCoeffs
from ..model.bundled import bundled_urdf
from ..model.ctc import TrackingGains
from ..model.robot import Payload, Robot, load_robot
from ..model.uncertainty import UncertaintyBox
from ..model.urdf_safety import content_sha256, parse_urdf_xml, read_urdf_text
from ..synthesis.weights import PerformanceWeights
from .base import Case, OffsetSineReference

__all__ = [
    "CASE_NAME",
    "CTC_LAMBDA0",
    "CTC_LAMBDA1",
    "GRAVITY",
    "JOINT_NAMES",
    "LINK_LENGTHS",
    "LINK_MASSES",
    "OMEGA_M",
    "PAPER_W1",
    "PAPER_W2",
    "PAYLOAD_COM",
    "PAYLOAD_RADIUS_OF_GYRATION",
    "SIM_HORIZON_S",
    "SIM_X0",
    "TABLE1",
    "XI_M",
    "compare_weights_with_paper",
    "compare_with_paper",
    "is_sr60_robot",
    "is_sr60_urdf",
    "paper_M",
    "paper_We",
    "paper_Wu",
    "paper_cover_weights",
    "paper_weights",
    "sr60_case",
    "sr60_content_sha256",
    "sr60_payload",
    "sr60_robot",
    "sr60_urdf_path",
    "table1_box",
]


#: Name of the paper's case.
CASE_NAME = "sr60-ismcr2018"

#: Joint names of the bundled SR 60 URDF, in Pinocchio order.
JOINT_NAMES: tuple[str, ...] = ("joint1", "joint2", "joint3", "joint4")

#: Segment masses printed in the paper [kg]: m1, m2, m3 (m3 = everything moved by joint 3
#: except the payload).
LINK_MASSES: tuple[float, float, float] = (15.0, 12.0, 3.0)

#: Lengths l1, l2 of the two arm segments [m].
LINK_LENGTHS: tuple[float, float] = (0.5, 0.4)

#: Standard gravity used by Pinocchio's default model [m/s^2].
GRAVITY = 9.81

#: Table 1 of the paper: (name, nominal, low, high, kind, joint index or None).
#: ``kind`` is ``"mass"`` for the payload and ``"friction"`` for a viscous coefficient
#: [N m s/rad for revolute joints, N s/m for the prismatic joint 3].
TABLE1: tuple[tuple[str, float, float, float, str, int | None], ...] = (
    ("m4", 3.0, 2.0, 4.0, "mass", None),
    ("Fv1", 0.5, 0.2, 0.8, "friction", 0),
    ("Fv2", 0.5, 0.2, 0.8, "friction", 1),
    ("Fv3", 0.05, 0.02, 0.08, "friction", 2),
    ("Fv4", 0.5, 0.2, 0.8, "friction", 3),
)

#: Payload model (not in the paper; ``docs/paper.md``): a rigid body fixed to link 4,
#: centre of mass 5 cm below the tool flange (joint 4 frame, z up; positive q3 points down),
#: equal principal radii of gyration. Computed torque alone must be stable at every vertex of the
#: 3-level grid, which needs a large enough nominal D44; 0.28 m gives margin.
PAYLOAD_COM: tuple[float, float, float] = (0.0, 0.0, -0.05)
PAYLOAD_RADIUS_OF_GYRATION = 0.28

#: Reference model M(s) = wm^2 / (s^2 + 2 xi wm s + wm^2).
OMEGA_M = 2.0
XI_M = 0.8

#: Tracking gains of the linear law v = lambda0 (y_r - q) - lambda1 qd, so that G0 = M.
CTC_LAMBDA0 = OMEGA_M**2
CTC_LAMBDA1 = 2.0 * XI_M * OMEGA_M

#: Simulation set-up: x(0) = [q(0); qd(0)], horizon [s]; the reference is sin(t) on every joint.
SIM_X0: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0)
SIM_HORIZON_S = 20.0

#: The paper's printed ``ucover`` weights (OCR reading, ``docs/paper.md``); for comparison only, they
#: depend on inertia data the paper does not give.
PAPER_W1: tuple[TFCoeffs, ...] = (
    ((0.2684, 0.009635, 2.541e-5), (1.0, 2.097, 0.03992)),
    ((0.3504, 0.6235, 0.001139), (1.0, 3.459, 3.105)),
    ((0.4894, 0.3171, 0.007531), (1.0, 3.108, 3.82)),
    ((1.154, 0.3297, 0.001853), (1.0, 3.905, 1.819)),
)
PAPER_W2: tuple[TFCoeffs, ...] = (
    ((0.7388, 0.3062, 0.002246), (1.0, 3.799, 1.828)),
    ((0.7177, 8.693, 0.01301), (1.0, 15.45, 32.65)),
    ((0.4894, 0.3171, 0.007531), (1.0, 3.108, 3.82)),
    ((0.755, 0.3884, 0.006696), (1.0, 43.50, 3.632)),
)


def paper_M(omega_m: float = OMEGA_M, xi: float = XI_M, n_joints: int = 4) -> tuple[TFCoeffs, ...]:
    """Reference model ``M(s) = wm^2 / (s^2 + 2 xi wm s + wm^2)`` per joint."""
    entry = ((omega_m**2,), (1.0, 2.0 * xi * omega_m, omega_m**2))
    return tuple(entry for _ in range(n_joints))


def paper_We(omega_m: float = OMEGA_M) -> tuple[TFCoeffs, ...]:
    """Error weight ``We`` (the paper's low-pass weight, DC gain 500 on joints 1 and 2).

    ``diag(1000 wm/(s + 2 wm), 1000 wm/(s + 2 wm), 1000 wm/(20 s + 2 wm), 1000 wm/(40 s + 2 wm))``
    as read in ``docs/paper.md`` (the stray OCR digits around entries 3 and 4 are dropped).
    """
    k = 1000.0 * omega_m
    return (
        ((k,), (1.0, 2.0 * omega_m)),
        ((k,), (1.0, 2.0 * omega_m)),
        ((k,), (20.0, 2.0 * omega_m)),
        ((k,), (40.0, 2.0 * omega_m)),
    )


def paper_Wu(omega_m: float = OMEGA_M, joint4_gain: float = 140.0) -> tuple[TFCoeffs, ...]:
    """Input weight ``Wu`` on the compensator output (the paper's high-pass weight).

    ``g (s + 10 wm)^2 / (s + 200 wm)^2`` with ``g = 40`` on joints 1..3 and ``g = 140`` on
    joint 4 as printed (pass ``joint4_gain=40`` if the leading "1" is OCR noise).
    """
    a, b = 10.0 * omega_m, 200.0 * omega_m
    out = []
    for g in (40.0, 40.0, 40.0, joint4_gain):
        out.append(((g, 2.0 * g * a, g * a * a), (1.0, 2.0 * b, b * b)))
    return tuple(out)


def sr60_urdf_path() -> Path:
    """Path of the bundled Bosch Turboscara SR 60 URDF (RRTR)."""
    return bundled_urdf("bosch_sr60")


@functools.lru_cache(maxsize=1)
def sr60_content_sha256() -> str:
    """Content hash of the bundled SR 60 (:func:`~scara_robust.model.urdf_safety.content_sha256`)."""
    path, text = read_urdf_text(sr60_urdf_path())
    return content_sha256(parse_urdf_xml(text, source=str(path)))


def is_sr60_urdf(urdf: str | Path) -> bool:
    """Whether the file ``urdf`` holds the bundled SR 60, wherever it lives.

    The *content* decides: comments, whitespace and the spelling of numbers are ignored, so a
    reformatted copy is still the SR 60 (Pinocchio builds the same model from it); any change to
    an element, an attribute or a value makes it another robot.
    """
    try:
        path, text = read_urdf_text(urdf)
        return content_sha256(parse_urdf_xml(text, source=str(path))) == sr60_content_sha256()
    except URDFError:
        return False


def is_sr60_robot(robot: Robot) -> bool:
    """Whether ``robot`` was loaded from the SR 60's content with no joint locked."""
    return robot.content_sha256 == sr60_content_sha256() and not robot.locked


def sr60_payload(mass: float = TABLE1[0][1]) -> Payload:
    """The payload of the paper's case (see ``docs/paper.md``) on joint 4 of the bundled SR 60."""
    return Payload(
        parent_joint=JOINT_NAMES[3],
        placement=np.eye(4),
        mass_nominal=mass,
        com=np.array(PAYLOAD_COM),
        inertia_per_kg=np.eye(3) * PAYLOAD_RADIUS_OF_GYRATION**2,
    )


#: The robust design's choices on the SR 60 (not the paper's: ``docs/robust_design.md``).
#: The initial joint velocities of the paper's simulation make joints 1 and 2's error mostly a
#: transient that only a faster loop removes: their levels are a third of their optimum; joint
#: 4, which the payload couples to them, half of it.
ROBUST_JOINT_EMPHASIS = (10.0 / 3.0, 10.0 / 3.0, 1.0, 2.0)
#: the disturbance channel (what the linearization misses) ten times its bound, so that the
#: robust level bounds mostly the rejection of the uncertainty's effect
ROBUST_DISTURBANCE_EMPHASIS = 10.0


def sr60_robot(**kwargs: object) -> Robot:
    """Load the bundled SR 60 with the paper's payload (keyword arguments go to ``load_robot``)."""
    kwargs.setdefault("payload", sr60_payload())
    return load_robot(sr60_urdf_path(), **kwargs)  # type: ignore[arg-type]


def sr60_case() -> Case:
    """The paper's setting as a case: payload, Table 1, gains, weights, ``sin t``, ``x(0)``."""
    return Case(
        name=CASE_NAME,
        title="Bosch Turboscara SR 60 as in the ISMCR 2018 paper (payload, Table 1, sin t)",
        payload=sr60_payload(),
        box=table1_box(),
        gains=TrackingGains.uniform(4, CTC_LAMBDA0, CTC_LAMBDA1),
        We=paper_We(),
        Wu=paper_Wu(),
        reference=OffsetSineReference(offset=(0.0,) * 4, amplitude=(1.0,) * 4),
        x0=SIM_X0,
        horizon_s=SIM_HORIZON_S,
        cover_reference=(PAPER_W1, PAPER_W2),
        robust_joint_emphasis=ROBUST_JOINT_EMPHASIS,
        robust_disturbance_emphasis=ROBUST_DISTURBANCE_EMPHASIS,
    )


def table1_box() -> UncertaintyBox:
    """Table 1 of the paper as an :class:`~scara_robust.model.uncertainty.UncertaintyBox`."""
    return UncertaintyBox.from_rows(TABLE1)


def paper_weights(
    n_joints: int = 4,
    *,
    omega_m: float = OMEGA_M,
    xi: float = XI_M,
    joint4_gain: float = 140.0,
) -> PerformanceWeights:
    """The paper's reference model and performance weights (``docs/paper.md`` reading).

    Parameters
    ----------
    n_joints : int, optional
        Number of joints, 1 to 4 (the first ``n_joints`` printed entries are used).
    omega_m, xi : float, optional
        Reference-model bandwidth [rad/s] and damping.
    joint4_gain : float, optional
        High-frequency gain of ``Wu`` on joint 4 (140 as printed; 40 if the leading "1" is OCR
        noise).

    Returns
    -------
    PerformanceWeights
        ``M = wm^2/(s^2 + 2 xi wm s + wm^2)``, the low-pass ``We`` and the high-pass ``Wu``.
    """
    if not 1 <= n_joints <= 4:
        raise ParameterError(f"the paper prints weights for 1 to 4 joints, got n_joints={n_joints}")
    M = paper_M(omega_m, xi, 4)[:n_joints]
    We = paper_We(omega_m)[:n_joints]
    Wu = paper_Wu(omega_m, joint4_gain)[:n_joints]
    return PerformanceWeights(
        M=tuple(control.tf(*e) for e in M),
        We=tuple(control.tf(*e) for e in We),
        Wu=tuple(control.tf(*e) for e in Wu),
    )


def paper_cover_weights(
    n_joints: int = 4,
) -> tuple[tuple[control.TransferFunction, ...], tuple[control.TransferFunction, ...]]:
    """The paper's printed ``ucover`` weights ``(W1, W2)`` per joint, as TransferFunctions.

    For comparison and tests only: they depend on inertia data the paper does not give.

    Parameters
    ----------
    n_joints : int, optional
        Number of joints, 1 to 4 (the first ``n_joints`` printed entries are used).

    Returns
    -------
    W1, W2 : tuple of control.TransferFunction
        Output multiplicative cover weights, ``G = (I + W2 Δ W1) G0``.
    """
    if not 1 <= n_joints <= 4:
        raise ParameterError(f"the paper prints W1, W2 for 1 to 4 joints, got {n_joints}")
    W1 = tuple(control.tf(*e) for e in PAPER_W1[:n_joints])
    W2 = tuple(control.tf(*e) for e in PAPER_W2[:n_joints])
    return W1, W2


def compare_weights_with_paper(
    W1: Sequence[control.TransferFunction],
    W2: Sequence[control.TransferFunction],
    omega: Sequence[float] = (0.1, 1.0, 10.0, 100.0),
) -> CoverComparison:
    """``|W1,kk W2,kk|`` at ``omega``: the given diagonal weights vs. the paper's printed ones."""
    return compare_weights(W1, W2, PAPER_W1, PAPER_W2, omega)


def compare_with_paper(
    cover: CoverResult, omega: Sequence[float] = (0.1, 1.0, 10.0, 100.0)
) -> CoverComparison:
    """:func:`compare_weights_with_paper` for a fitted cover."""
    return compare_weights(cover.W1, cover.W2, PAPER_W1, PAPER_W2, omega)
