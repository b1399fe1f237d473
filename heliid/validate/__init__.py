"""Closed-loop validation: linear robustness analysis, nonlinear scenarios and metrics, Monte Carlo, reports.

- :func:`linear_analysis` poles, loop-at-a-time and disk margins, wind H-infinity norm, sensitivity,
  attitude bandwidth and phase delay, each checked against its guideline (:mod:`.guidelines`).
- :func:`robustness` the same loops on models drawn from the identified parameter covariance.
"""

from heliid.validate.guidelines import GUIDELINES, Check
from heliid.validate.linear import LinearAnalysis, LinearController, as_linear_controller, linear_analysis
from heliid.validate.robust import RobustnessResult, robustness

__all__ = ["GUIDELINES", "Check", "LinearAnalysis", "LinearController", "as_linear_controller", "linear_analysis",
           "RobustnessResult", "robustness"]
