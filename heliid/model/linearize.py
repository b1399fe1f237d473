"""Linearization of the nonlinear model about a trim point (eq. 18) and its reductions (eq. 19).

``linearize`` differentiates ``rhs_body_wind`` by central differences with a step per variable scaled to
that variable's natural size, giving A (23x23), B (23x4) and E' = df/dV_wind (23x3, body-axis wind, the
paper's E'). ``method="richardson"`` extrapolates two larger-step central differences instead: a second,
independent estimate the tests compare against.

Reductions (``LinearModel.reduce``):

- ``"paper9"``: x = [phi, theta, p, q, a_s, b_s, r, yaw_int, psi] (eq. 19, yaw_int = delta'_ped's state).
  The servo states are residualized (quasi-steady: their poles at ~38 rad/s are not in eq. 19) and the
  translational states (position, u, v, w) are dropped. u, v, w cannot be outputs of this model: they are
  not states of it and are not algebraic functions of its states (ERRATA rows 18-19) — use the full model
  or ``"hover"`` for them. Outputs: phi, theta, p, q, r, psi.
- ``"hover"``: u, v, w, phi, theta, psi, p, q, r, a_s, b_s, yaw_int (servos residualized, position dropped:
  in ground effect this loses the small height stiffness d(w_dot)/d(pos_d)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from heliid.model.dynamics import rhs, rhs_body_wind
from heliid.model.params import HelicopterParams
from heliid.model.rotations import rotation_nb
from heliid.model.states import INPUT_NAMES, N_STATES, STATE_NAMES, WIND_NAMES
from heliid.model.trim import TrimPoint

__all__ = ["linearize", "LinearModel", "REDUCTIONS", "STATE_STEP_SCALE"]

#: natural size of each state (the finite-difference step is REL_STEP times this)
STATE_STEP_SCALE = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.01, 0.01, 0.1,
                             0.01, 0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0.1])
INPUT_STEP_SCALE = np.array([0.01, 0.01, 0.01, 0.01])
WIND_STEP_SCALE = np.array([1.0, 1.0, 1.0])
REL_STEP = 1e-5

SERVO_STATES = tuple(n for n in STATE_NAMES if n.startswith("servo_"))
REDUCTIONS: dict[str, dict[str, tuple[str, ...]]] = {
    "paper9": {"states": ("phi", "theta", "p", "q", "a_s", "b_s", "r", "yaw_int", "psi"),
               "outputs": ("phi", "theta", "p", "q", "r", "psi")},
    "hover": {"states": ("u", "v", "w", "phi", "theta", "psi", "p", "q", "r", "a_s", "b_s", "yaw_int"),
              "outputs": ("u", "v", "w", "phi", "theta", "psi", "p", "q", "r")},
}


@dataclass
class LinearModel:
    """x' = A x + B u + E w (deviations from trim), y = C x + D u; names on every row and column."""

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: list[str]
    inputs: list[str]
    outputs: list[str]
    disturbances: list[str]
    trim: TrimPoint
    structure: str = "full"
    wind_frame: str = "body"
    info: dict[str, Any] = field(default_factory=dict)

    def index(self, name: str) -> int:
        return self.states.index(name)

    def entry(self, matrix: str, row: str, col: str) -> float:
        """A named entry, e.g. ``entry("A", "w", "w")`` (Z_w) or ``entry("B", "a_s", "delta_lon")``."""
        M = getattr(self, matrix)
        cols = {"A": self.states, "B": self.inputs, "E": self.disturbances}[matrix]
        return float(M[self.states.index(row), cols.index(col)])

    # ------------------------------------------------------------------ reductions
    def reduce(self, kind: str = "paper9") -> "LinearModel":
        """``"paper9"`` (eq. 19) or ``"hover"``: residualize the servos, keep the listed states."""
        if kind not in REDUCTIONS:
            raise ValueError(f"unknown reduction {kind!r}; choose from {', '.join(REDUCTIONS)}")
        fast = [self.states.index(n) for n in SERVO_STATES if n in self.states]
        slow = [i for i in range(len(self.states)) if i not in fast]
        A, B, E = self.A, self.B, self.E
        if fast:  # singular perturbation: 0 = A_fs x_s + A_ff x_f + B_f u + E_f w
            Aff_inv = np.linalg.inv(A[np.ix_(fast, fast)])
            Asf = A[np.ix_(slow, fast)]
            A_r = A[np.ix_(slow, slow)] - Asf @ Aff_inv @ A[np.ix_(fast, slow)]
            B_r = B[slow] - Asf @ Aff_inv @ B[fast]
            E_r = E[slow] - Asf @ Aff_inv @ E[fast]
        else:
            A_r, B_r, E_r = A, B, E
        names = [self.states[i] for i in slow]
        keep = [names.index(n) for n in REDUCTIONS[kind]["states"]]
        states = list(REDUCTIONS[kind]["states"])
        outputs = list(REDUCTIONS[kind]["outputs"])
        C = np.zeros((len(outputs), len(states)))
        for j, o in enumerate(outputs):
            C[j, states.index(o)] = 1.0
        return LinearModel(A=A_r[np.ix_(keep, keep)], B=B_r[keep], E=E_r[keep], C=C,
                           D=np.zeros((len(outputs), len(self.inputs))), states=states, inputs=list(self.inputs),
                           outputs=outputs, disturbances=list(self.disturbances), trim=self.trim, structure=kind,
                           wind_frame=self.wind_frame,
                           info={**self.info, "reduction": "servos residualized, translation/position dropped"})

    # ------------------------------------------------------------------ conversions
    def to_statespace(self, with_disturbance: bool = False):
        """python-control StateSpace with named states, inputs (+ winds if asked) and outputs."""
        import control

        B, D, inputs = self.B, self.D, list(self.inputs)
        if with_disturbance:
            B = np.hstack([B, self.E])
            D = np.hstack([D, np.zeros((D.shape[0], self.E.shape[1]))])
            inputs += list(self.disturbances)
        return control.ss(self.A, B, self.C, D, states=list(self.states), inputs=inputs,
                          outputs=list(self.outputs), name=self.structure)

    def to_model(self):
        """``heliid.ident.IdentifiedModel(source="physical", E_source="physical")`` (MODEL.json)."""
        from heliid.ident.model_file import IdentifiedModel

        return IdentifiedModel(
            A=self.A, B=self.B, C=self.C, D=self.D, states=list(self.states), inputs=list(self.inputs),
            outputs=list(self.outputs), E=self.E, disturbances=list(self.disturbances), structure=self.structure,
            source="physical", E_source="physical", trim=self.trim.to_dict(),
            extra={"provenance": {"by": "heliid.model.linearize", "wind_frame": self.wind_frame, **self.info},
                   "params": self.trim.params.to_dict()})

    # ------------------------------------------------------------------ modes
    def eigen(self) -> list[dict[str, Any]]:
        """Eigenvalues with natural frequency, damping and a mode name from the participation factors."""
        lam, V = np.linalg.eig(self.A)
        W = np.linalg.inv(V)               # rows: left eigenvectors (scaling-free participation)
        part = np.abs(W.T * V)             # part[k, i]: state k in mode i
        part /= part.sum(axis=0, keepdims=True)
        out = []
        for i, l in enumerate(lam):
            if l.imag < -1e-12:
                continue                   # report each complex pair once
            share = {n: float(part[k, i]) for k, n in enumerate(self.states)}
            wn = abs(l)
            out.append({"eigenvalue": complex(l), "wn_rad_s": float(wn),
                        "zeta": float(-l.real / wn) if wn > 1e-12 else float("nan"),
                        "mode": _classify(l, share), "stable": bool(l.real < 0),
                        "dominant": sorted(share, key=share.get, reverse=True)[:3]})
        return sorted(out, key=lambda d: d["wn_rad_s"])


_GROUPS = {
    "servo": SERVO_STATES, "flapping": ("a_s", "b_s"), "heave": ("w",), "yaw": ("r", "yaw_int", "psi"),
    "position": ("pos_n", "pos_e", "pos_d"), "longitudinal": ("u", "theta", "q"), "lateral": ("v", "phi", "p"),
}


def _classify(lam: complex, share: dict[str, float]) -> str:
    g = {k: sum(share.get(n, 0.0) for n in v) for k, v in _GROUPS.items()}
    top = max(g, key=g.get)
    if abs(lam) < 1e-7:
        return {"position": "position (integrator)", "yaw": "heading (integrator)"}.get(top, f"{top} (neutral)")
    if top == "position" and share.get("pos_d", 0.0) >= share.get("pos_n", 0.0) + share.get("pos_e", 0.0):
        return "heave / height (ground-effect stiffness)"
    if top == "servo":
        return "servo"
    if top == "flapping":
        return "flapping / body-coupled roll-pitch"
    if top == "heave":
        return "heave"
    if top == "yaw":
        return "yaw (gyro loop)"
    if top in ("longitudinal", "lateral", "position"):
        side = "longitudinal" if g["longitudinal"] >= g["lateral"] else "lateral"
        if abs(lam) > 5.0:
            return f"{side} body-coupled ({'pitch' if side == 'longitudinal' else 'roll'})"
        return f"{side} phugoid / pendulum-like"
    return top


def _jacobians(f, x0, u0, w0, scale_x, scale_u, scale_w, rel):
    n, m, k = len(x0), len(u0), len(w0)
    A, B, E = np.empty((n, n)), np.empty((n, m)), np.empty((n, k))
    for M, z0, sc, slot in ((A, x0, scale_x, 0), (B, u0, scale_u, 1), (E, w0, scale_w, 2)):
        for j in range(len(z0)):
            h = rel * sc[j]
            args_p = [x0.copy(), u0.copy(), w0.copy()]
            args_m = [x0.copy(), u0.copy(), w0.copy()]
            args_p[slot][j] += h
            args_m[slot][j] -= h
            M[:, j] = (f(*args_p) - f(*args_m)) / (2 * h)
    return A, B, E


def linearize(params: HelicopterParams, trim_point: TrimPoint, wind_frame: str = "body",
              method: str = "central", rel_step: float = REL_STEP) -> LinearModel:
    """A, B, E' of the full 23-state model at ``trim_point`` (deviation variables, eq. 18).

    wind_frame : "body" (E' = df/d[u_wind, v_wind, w_wind], the paper's) or "ned" (df/d[wind_n, wind_e, wind_d]).
    method : "central" (default; step rel_step x natural size) or "richardson" ((4 D(h/2) - D(h)) / 3 with
    h = 100 rel_step x natural size, an independent check).
    """
    pv = params.to_vector()
    x0, u0 = np.array(trim_point.x, float), np.array(trim_point.u, float)
    wind_ned = np.asarray(trim_point.flight_condition.get("wind_ned", (0.0, 0.0, 0.0)), float)
    xdot = np.empty(N_STATES)
    if wind_frame == "body":
        w0 = rotation_nb(x0[6], x0[7], x0[8]).T @ wind_ned
        disturbances = list(WIND_NAMES)

        def f(x, u, w):
            rhs_body_wind(x, u, w, pv, xdot)
            return xdot.copy()
    elif wind_frame == "ned":
        w0 = wind_ned.copy()
        disturbances = ["wind_n", "wind_e", "wind_d"]

        def f(x, u, w):
            rhs(x, u, w, pv, xdot)
            return xdot.copy()
    else:
        raise ValueError("wind_frame must be 'body' or 'ned'")
    args = (f, x0, u0, w0, STATE_STEP_SCALE, INPUT_STEP_SCALE, WIND_STEP_SCALE)
    if method == "central":
        A, B, E = _jacobians(*args, rel_step)
    elif method == "richardson":
        h = 100 * rel_step
        coarse, fine = _jacobians(*args, h), _jacobians(*args, h / 2)
        A, B, E = ((4 * a - b) / 3 for a, b in zip(fine, coarse))
    else:
        raise ValueError("method must be 'central' or 'richardson'")
    names = list(STATE_NAMES)
    return LinearModel(A=A, B=B, E=E, C=np.eye(N_STATES), D=np.zeros((N_STATES, len(INPUT_NAMES))),
                       states=names, inputs=list(INPUT_NAMES), outputs=names, disturbances=disturbances,
                       trim=trim_point, structure="full", wind_frame=wind_frame,
                       info={"method": method, "rel_step": rel_step,
                             "flight_condition": dict(trim_point.flight_condition)})


def hover_mode_table(lin: LinearModel) -> list[dict[str, Any]]:
    """eigen() rounded for printing (degrees not involved)."""
    return [{**d, "eigenvalue": complex(round(d["eigenvalue"].real, 4), round(d["eigenvalue"].imag, 4)),
             "wn_rad_s": round(d["wn_rad_s"], 4), "zeta": None if math.isnan(d["zeta"]) else round(d["zeta"], 4)}
            for d in lin.eigen()]
