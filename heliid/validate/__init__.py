"""Closed-loop validation: linear robustness analysis, nonlinear scenarios and metrics, Monte Carlo, reports.

- :func:`linear_analysis` poles, loop-at-a-time and disk margins, wind H-infinity norm, sensitivity,
  attitude bandwidth and phase delay, each checked against its guideline (:mod:`.guidelines`).
- :func:`robustness` the same loops on models drawn from the identified parameter covariance.
- :func:`flown_analysis`, :func:`flown_robustness` the discrete observer-based loop that is actually
  flown (CONTROLLER.json ``discrete``) on the sampled model.
- :func:`fly_scenario` controllers flown through a named scenario (:mod:`.scenarios`) on the nonlinear
  simulator, metrics per flight phase (:mod:`.metrics`); failures are outcomes, not exceptions.
- :func:`run_campaign` Monte Carlo cases serially, on a process pool or on Dask (:mod:`.montecarlo`
  for perturbed-helicopter flights).
- :func:`validate` all of it into a results folder; :func:`write_report` HTML and Markdown from it.
"""

from heliid.validate.api import validate
from heliid.validate.campaign import run_campaign
from heliid.validate.discrete import flown_analysis, flown_robustness
from heliid.validate.flight import FlightOutcome, fly_scenario
from heliid.validate.guidelines import GUIDELINES, Check
from heliid.validate.linear import LinearAnalysis, LinearController, as_linear_controller, linear_analysis
from heliid.validate.report import write_report
from heliid.validate.robust import RobustnessResult, robustness
from heliid.validate.scenarios import SCENARIOS, Scenario, build_scenario, paper_scenario

__all__ = ["validate", "linear_analysis", "robustness", "fly_scenario", "run_campaign", "write_report",
           "flown_analysis", "flown_robustness",
           "GUIDELINES", "Check", "LinearAnalysis", "LinearController", "as_linear_controller", "RobustnessResult",
           "FlightOutcome", "SCENARIOS", "Scenario", "build_scenario", "paper_scenario"]
