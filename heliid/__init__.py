"""heliid: flight logs in, identified models and robust controllers out, for small unmanned helicopters.

Pipeline stages, each a subpackage whose public functions and artifact files are its only doors:

- :mod:`heliid.model`    the paper's nonlinear helicopter (eqs. 1-17), trim, linearization (eqs. 18-19)
- :mod:`heliid.sim`      fixed-step simulator, manoeuvres, gusts, sensors, baseline stabilizer
- :mod:`heliid.logs`     canonical flight tables, the onboard SD-card format, importers for real formats
- :mod:`heliid.ident`    frequency- and time-domain identification, E' from gust tests, verification
- :mod:`heliid.control`  H-infinity attitude synthesis (eqs. 20-25), model-free outer loop (eqs. 26-32)
- :mod:`heliid.validate` linear robustness analysis, nonlinear closed-loop validation, reports
"""

__version__ = "0.1.0"
