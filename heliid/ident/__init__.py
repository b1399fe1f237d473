"""Identification: frequency-domain (CIFER-class), time-domain, E' from gust tests, verification.

Frequency domain: :mod:`heliid.ident.frf` (FRFs, conditioning, composite windows),
:mod:`heliid.ident.fit` (CIFER cost, transfer-function and state-space fits),
:mod:`heliid.ident.structures` (model structures ``paper9``, ``hover``), :mod:`heliid.ident.stats`
(Cramer-Rao bounds, insensitivities, structure reduction), :mod:`heliid.ident.freq` (the whole
pipeline from flights to MODEL.json). The model artifact (MODEL.json) lives in
:mod:`heliid.ident.model_file`.
"""

from heliid.ident.fit import StateSpaceFit, TFFit, cifer_cost, fit_statespace, fit_transfer_function, select_pairs
from heliid.ident.freq import FreqIdentResult, find_sweeps, identify_freq
from heliid.ident.frf import FRF, compute_frfs, load_frf, window_lengths
from heliid.ident.model_file import IdentifiedModel, load_model
from heliid.ident.stats import FitStats, fit_statistics, reduce_structure
from heliid.ident.structures import Param, Structure, get_structure

__all__ = [
    "IdentifiedModel", "load_model",
    # frequency domain
    "FRF", "compute_frfs", "load_frf", "window_lengths",
    "StateSpaceFit", "TFFit", "fit_statespace", "fit_transfer_function", "select_pairs", "cifer_cost",
    "FitStats", "fit_statistics", "reduce_structure",
    "Param", "Structure", "get_structure",
    "FreqIdentResult", "identify_freq", "find_sweeps",
]
