"""H-infinity attitude synthesis (paper eqs. 20-25), the model-free outer loop (eqs. 26-32), LQR and PID
baselines, and the CONTROLLER.json artifact. See docs/control.md."""

from heliid.control.hinf import HinfResult, hinf_state_feedback
from heliid.control.norms import h2_norm, hinf_norm

__all__ = ["HinfResult", "hinf_state_feedback", "hinf_norm", "h2_norm"]
