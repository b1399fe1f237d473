"""MODEL.json: the identified (or physically derived) linear model, the artifact between identify and synth.

Layout (all numbers SI, angles in radians)::

    {
      "format": "heliid.model", "version": 1,
      "structure": "paper9",                      # name of the model structure
      "source": "identified" | "physical",        # how A, B, E were obtained
      "states": [...], "inputs": [...], "outputs": [...], "disturbances": ["u_wind", "v_wind", "w_wind"],
      "A": [[...]], "B": [[...]], "C": [[...]], "D": [[...]],
      "E": [[...]] | null, "E_source": "gust-identified" | "physical" | null,
      "input_delay_s": {"delta_lat": 0.0, ...},
      "parameters": [{"name", "value", "cr_percent", "insensitivity_percent", "free", "unit", "truth"?}],
      "parameter_map": [{"parameter", "matrix", "row", "col", "scale"}],   # M[row, col] += scale * value
      "covariance": {"names": [...], "matrix": [[...]]} | null,
      "trim": {"x": {...}, "u": {...}, "flight_condition": {...}},
      "fit": {...}, "frf": {...}, "provenance": {...}
    }

``parameter_map`` says where each free parameter sits in the matrices (structures linear in their
parameters, as stability-derivative models are), so :meth:`IdentifiedModel.sample` can draw models from
the parameter covariance without knowing the structure's code.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from heliid._io import atomic_write_json, read_json_file, sha256_json
from heliid.errors import ArtifactError

MODEL_FORMAT = "heliid.model"
MODEL_VERSION = 1
MATRICES = ("A", "B", "C", "D", "E")


@dataclass
class IdentifiedModel:
    """A linear model x' = A x + B u(t - tau) + E w, y = C x + D u with names on every signal."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: list[str]
    inputs: list[str]
    outputs: list[str]
    E: np.ndarray | None = None
    disturbances: list[str] = field(default_factory=lambda: ["u_wind", "v_wind", "w_wind"])
    structure: str = "custom"
    source: str = "identified"
    E_source: str | None = None
    input_delay_s: dict[str, float] = field(default_factory=dict)
    parameters: list[dict[str, Any]] = field(default_factory=list)
    parameter_map: list[dict[str, Any]] = field(default_factory=list)
    covariance: dict[str, Any] | None = None
    trim: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)  # fit, frf, provenance and other stage data

    def __post_init__(self) -> None:
        self.A = np.atleast_2d(np.asarray(self.A, dtype=float))
        self.B = np.atleast_2d(np.asarray(self.B, dtype=float))
        self.C = np.atleast_2d(np.asarray(self.C, dtype=float))
        self.D = np.atleast_2d(np.asarray(self.D, dtype=float))
        if self.E is not None:
            self.E = np.atleast_2d(np.asarray(self.E, dtype=float))
        n, m, p = len(self.states), len(self.inputs), len(self.outputs)
        shapes = {"A": (n, n), "B": (n, m), "C": (p, n), "D": (p, m)}
        if self.E is not None:
            shapes["E"] = (n, len(self.disturbances))
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise ArtifactError(f"matrix {name} has shape {getattr(self, name).shape}, names say {shape}")

    # ---------------------------------------------------------------- conversions
    def to_statespace(self, with_disturbance: bool = False, delay: str = "ignore", pade_order: int = 2):
        """A python-control StateSpace with named signals.

        with_disturbance : append the wind inputs (E) after the control inputs.
        delay : "ignore" (delays kept in ``input_delay_s`` beside the model) or "pade" (each input delay
            replaced by a Pade approximation of ``pade_order`` in series with that input).
        """
        import control

        B, D, inputs = self.B, self.D, list(self.inputs)
        if with_disturbance:
            if self.E is None:
                raise ArtifactError("this model has no disturbance matrix E")
            B = np.hstack([B, self.E])
            D = np.hstack([D, np.zeros((D.shape[0], self.E.shape[1]))])
            inputs += list(self.disturbances)
        sys = control.ss(self.A, B, self.C, D, states=list(self.states), inputs=inputs,
                         outputs=list(self.outputs), name=self.structure)
        if delay == "pade" and any(v > 0 for v in self.input_delay_s.values()):
            blocks = []
            for name in inputs:
                tau = float(self.input_delay_s.get(name, 0.0))
                if tau > 0:
                    num, den = control.pade(tau, pade_order)
                    blocks.append(control.ss(control.tf(num, den)))
                else:
                    blocks.append(control.ss([], [], [], [[1.0]]))
            delays = blocks[0]
            for b in blocks[1:]:
                delays = control.append(delays, b)
            delays = control.ss(delays.A, delays.B, delays.C, delays.D, inputs=inputs,
                                outputs=[f"{i}_delayed" for i in inputs])
            plant = control.ss(sys.A, sys.B, sys.C, sys.D, states=list(self.states),
                               inputs=[f"{i}_delayed" for i in inputs], outputs=list(self.outputs))
            sys = control.interconnect([delays, plant], inplist=inputs, outlist=list(self.outputs))
        elif delay not in ("ignore", "pade"):
            raise ValueError("delay must be 'ignore' or 'pade'")
        return sys

    def index(self, kind: str, name: str) -> int:
        """Position of a named state / input / output / disturbance."""
        names = {"state": self.states, "input": self.inputs, "output": self.outputs,
                 "disturbance": self.disturbances}[kind]
        try:
            return names.index(name)
        except ValueError:
            raise ArtifactError(f"model has no {kind} named {name!r} (has {', '.join(names)})") from None

    # ---------------------------------------------------------------- uncertainty
    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> list["IdentifiedModel"]:
        """Draw n models from the parameter covariance (Gaussian), via ``parameter_map``.

        Needs ``covariance`` and ``parameter_map``; a model without them has no identified uncertainty.
        """
        if not self.covariance or not self.parameter_map:
            raise ArtifactError("this model has no parameter covariance to sample from")
        rng = np.random.default_rng(rng)
        names = list(self.covariance["names"])
        cov = np.asarray(self.covariance["matrix"], dtype=float)
        values = {p["name"]: float(p["value"]) for p in self.parameters}
        mean = np.array([values[nm] for nm in names])
        draws = rng.multivariate_normal(mean, cov, size=n, method="eigh")
        out = []
        for d in draws:
            mats = {k: (None if getattr(self, k) is None else getattr(self, k).copy()) for k in MATRICES}
            for entry in self.parameter_map:
                if entry["parameter"] not in names:
                    continue
                delta = d[names.index(entry["parameter"])] - values[entry["parameter"]]
                mats[entry["matrix"]][entry["row"], entry["col"]] += entry.get("scale", 1.0) * delta
            out.append(IdentifiedModel(**{**self._fields(), **mats}))
        return out

    # ---------------------------------------------------------------- files
    def _fields(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"format": MODEL_FORMAT, "version": MODEL_VERSION}
        for k, v in self._fields().items():
            if k == "extra":
                continue
            d[k] = v.tolist() if isinstance(v, np.ndarray) else v
        d.update(self.extra)
        return d

    def content_hash(self) -> str:
        """SHA-256 of the model's canonical JSON: how controllers name the model they were designed on."""
        return sha256_json(self.to_dict())

    def save(self, path: str | os.PathLike) -> Path:
        return atomic_write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls, d: dict[str, Any], path: str | None = None) -> "IdentifiedModel":
        if d.get("format") != MODEL_FORMAT:
            raise ArtifactError(f"format is {d.get('format')!r}, expected {MODEL_FORMAT!r}", path)
        if int(d.get("version", 0)) > MODEL_VERSION:
            raise ArtifactError(f"model format version {d['version']} is newer than this heliid reads", path)
        known = set(cls.__dataclass_fields__) - {"extra"}
        missing = [k for k in ("A", "B", "C", "D", "states", "inputs", "outputs") if k not in d]
        if missing:
            raise ArtifactError(f"missing keys: {', '.join(missing)}", path)
        kwargs = {k: d[k] for k in known if k in d}
        extra = {k: v for k, v in d.items() if k not in known and k not in ("format", "version")}
        try:
            return cls(**kwargs, extra=extra)
        except ArtifactError as exc:
            raise ArtifactError(exc.message, path) from None


def load_model(path: str | os.PathLike) -> IdentifiedModel:
    """Read a MODEL.json written by heliid (identify, or the physical linearization)."""
    return IdentifiedModel.from_dict(read_json_file(path, "model"), str(path))
