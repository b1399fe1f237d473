"""Identification: frequency-domain (CIFER-class), time-domain, E' from gust tests, verification.

Frequency domain: :mod:`heliid.ident.frf` (FRFs, conditioning, composite windows),
:mod:`heliid.ident.fit` (CIFER cost, transfer-function and state-space fits),
:mod:`heliid.ident.structures` (model structures ``paper9``, ``hover``), :mod:`heliid.ident.stats`
(Cramer-Rao bounds, insensitivities, structure reduction), :mod:`heliid.ident.freq` (the whole
pipeline from flights to MODEL.json). Time domain (``docs/identification-time.md``):
:mod:`heliid.ident.time` (equation error, output error), :mod:`heliid.ident.greybox` (nonlinear grey box
through the simulator), :mod:`heliid.ident.ground_effect`, :mod:`heliid.ident.gust` (E' from gust
flights), :mod:`heliid.ident.verify` (TIC, residual tests). The model artifact (MODEL.json) lives in
:mod:`heliid.ident.model_file`.
"""

from heliid.ident.fit import StateSpaceFit, TFFit, cifer_cost, fit_statespace, fit_transfer_function, select_pairs
from heliid.ident.freq import FreqIdentResult, find_sweeps, identify_freq
from heliid.ident.frf import FRF, compute_frfs, load_frf, window_lengths
from heliid.ident.greybox import GreyBox, GreyBoxResult, PlaybackController
from heliid.ident.ground_effect import GroundEffectResult, fit_ground_effect
from heliid.ident.gust import (
    GustResult,
    NoWindMeasurementError,
    body_wind,
    fit_e_frequency,
    fit_e_time,
    identify_gust,
    physical_e,
    wind_excitation,
)
from heliid.ident.model_file import IdentifiedModel, load_model
from heliid.ident.stats import FitStats, fit_statistics, reduce_structure
from heliid.ident.structures import Param, Structure, get_structure
from heliid.ident.time import (
    EquationError,
    OutputError,
    matrix_structure,
    regress,
    simulate_linear,
    smooth_derivative,
    stepwise_regression,
)
from heliid.ident.verify import VerificationResult, j_rms, residual_analysis, tic, verify

__all__ = [
    "IdentifiedModel", "load_model",
    # frequency domain
    "FRF", "compute_frfs", "load_frf", "window_lengths",
    "StateSpaceFit", "TFFit", "fit_statespace", "fit_transfer_function", "select_pairs", "cifer_cost",
    "FitStats", "fit_statistics", "reduce_structure",
    "Param", "Structure", "get_structure",
    "FreqIdentResult", "identify_freq", "find_sweeps",
    # time domain, gust E', verification
    "EquationError", "OutputError", "regress", "stepwise_regression", "smooth_derivative", "matrix_structure",
    "simulate_linear", "GreyBox", "GreyBoxResult", "PlaybackController", "fit_ground_effect", "GroundEffectResult",
    "identify_gust", "wind_excitation", "fit_e_time", "fit_e_frequency", "body_wind", "physical_e", "GustResult",
    "NoWindMeasurementError", "verify", "VerificationResult", "tic", "j_rms", "residual_analysis",
]
