"""CONTROLLER.json: the designed controller, the artifact between synth and validate.

``ControllerDesign`` wraps the design dictionary written by :func:`heliid.control.synthesize` (numpy
arrays become nested lists). Layout (SI, rad)::

    {"format": "heliid.controller", "version": 1, "kind": "hinf_ppc" | "lqr" | "pid",
     "rate_hz", "states", "inputs", "trim": {"x", "u"}, "model": {"content_hash", "path", ...},
     "plant": {"A", "B", "E"}, "weights": {"C", "D", "state_allow", "input_allow"},
     "gamma": {"gamma_opt", "gamma", "gamma_paper", "rule", "closed_loop_hinf_norm"},
     "F", "G", "P", "closed_loop_poles", "outer": {...}, "observer": {"L", ...}, "thrust": {...},
     "discrete": {"rate_hz", "method", "Ad", "Bd", "Ak", "Bk", "Ck", "Dk"}, "pid": {...}, "notes": [...]}

The flying controller (:func:`heliid.control.load_controller`) is built from this content only.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from heliid._io import atomic_write_json, read_json_file, sha256_json, to_json_text
from heliid.errors import ArtifactError

__all__ = ["ControllerDesign", "CONTROLLER_FORMAT", "CONTROLLER_VERSION"]

CONTROLLER_FORMAT = "heliid.controller"
CONTROLLER_VERSION = 1
_REQUIRED = {"hinf_ppc": ("F", "G", "discrete", "outer", "thrust", "trim", "gamma", "navigation"),
             "lqr": ("F", "G", "discrete", "outer", "thrust", "trim", "navigation"),
             "pid": ("pid", "outer", "thrust", "trim")}


class ControllerDesign:
    """A controller design: plain JSON-able data plus accessors. ``d[key]`` reads the data."""

    def __init__(self, data: dict[str, Any]):
        self.data = json.loads(to_json_text(data, indent=None))  # canonical: lists, floats, no numpy

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    def get(self, key: str, default: Any = None) -> Any:
        return self.data.get(key, default)

    @property
    def kind(self) -> str:
        return self.data["kind"]

    def array(self, *keys: str) -> np.ndarray:
        """A stored matrix as a float64 array, e.g. ``array("discrete", "Ak")``."""
        v: Any = self.data
        for k in keys:
            v = v[k]
        return np.asarray(v, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        return {"format": CONTROLLER_FORMAT, "version": CONTROLLER_VERSION, **self.data}

    def content_hash(self) -> str:
        return sha256_json(self.to_dict())

    def save(self, path: str | os.PathLike) -> Path:
        """Write CONTROLLER.json atomically."""
        return atomic_write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls, d: dict[str, Any], path: str | None = None) -> "ControllerDesign":
        if not isinstance(d, dict) or d.get("format") != CONTROLLER_FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise ArtifactError(f"format is {got!r}, expected {CONTROLLER_FORMAT!r}", path)
        if int(d.get("version", 0)) > CONTROLLER_VERSION:
            raise ArtifactError(f"controller format version {d['version']} is newer than this heliid reads", path)
        kind = d.get("kind")
        if kind not in _REQUIRED:
            raise ArtifactError(f"unknown controller kind {kind!r}", path, "kind")
        missing = [k for k in _REQUIRED[kind] + ("rate_hz",) if k not in d]
        if missing:
            raise ArtifactError(f"missing keys: {', '.join(missing)}", path)
        return cls({k: v for k, v in d.items() if k not in ("format", "version")})

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ControllerDesign":
        return cls.from_dict(read_json_file(path, "controller"), str(path))
