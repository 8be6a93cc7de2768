"""H∞ synthesis of the robustifying compensator, verified; robustness analysis."""

from __future__ import annotations

from .core import STRUCTURES, SynthesisSettings, synthesize
from .hinf import (
    HinfSettings,
    HinfSolution,
    check_regularity,
    closed_loop,
    eigenvalues,
    freqresp,
    hinf_norm,
    hinfsyn,
    sigma_max,
    sigma_max_batch,
    sweep_norm,
)
from .plant import TorqueChannel, build_augmented_plant, build_augmented_plant_mimo
from .results import JointSynthesis, SynthesisResult, SynthesisTimings
from .robustness import (
    MuResult,
    RobustStabilityResult,
    WorstCaseResult,
    closed_loop_poles,
    mu_analysis,
    robust_stability,
    worst_case_pole,
)
from .weights import PerformanceWeights

__all__ = [
    "STRUCTURES",
    "HinfSettings",
    "HinfSolution",
    "JointSynthesis",
    "MuResult",
    "PerformanceWeights",
    "RobustStabilityResult",
    "SynthesisResult",
    "SynthesisSettings",
    "SynthesisTimings",
    "TorqueChannel",
    "WorstCaseResult",
    "build_augmented_plant",
    "build_augmented_plant_mimo",
    "check_regularity",
    "closed_loop",
    "closed_loop_poles",
    "eigenvalues",
    "freqresp",
    "hinf_norm",
    "hinfsyn",
    "mu_analysis",
    "robust_stability",
    "sigma_max",
    "sigma_max_batch",
    "sweep_norm",
    "synthesize",
    "worst_case_pole",
]
