"""Identification: frequency-domain (CIFER-class), time-domain, E' from gust tests, verification.

The model artifact (MODEL.json) lives in :mod:`heliid.ident.model_file`.
"""

from heliid.ident.model_file import IdentifiedModel, load_model

__all__ = ["IdentifiedModel", "load_model"]
