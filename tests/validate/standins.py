"""Small stand-in plants and controllers for validation tests (no dependency on the other stages)."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from heliid.ident import IdentifiedModel
from heliid.validate.linear import LinearController

STATES = ["phi", "theta", "p", "q", "r", "psi"]
INPUTS = ["delta_lat", "delta_lon", "delta_ped", "delta_col"]


def attitude_plant(coupling: float = 0.3, with_cov: bool = True, delay_s: float = 0.0) -> IdentifiedModel:
    """Three rate-damped attitude axes with cross-coupling and wind inputs; unstable-free but lightly damped."""
    n = len(STATES)
    A = np.zeros((n, n))
    A[0, 2] = A[1, 3] = A[5, 4] = 1.0
    A[2, 2], A[3, 3], A[4, 4] = -1.0, -0.8, -2.0
    A[2, 3], A[3, 2] = coupling, -coupling
    A[2, 0], A[3, 1] = -0.5, -0.3  # speed-stability stand-in
    B = np.zeros((n, 4))
    B[2, 0], B[3, 1], B[4, 2] = 30.0, 25.0, 15.0
    B[3, 0] = 3.0
    E = np.zeros((n, 3))
    E[2, 1], E[3, 0], E[4, 1] = 0.4, -0.3, 0.1
    params, pmap = [], []
    for name, (r, c) in {"Lp": (2, 2), "Mq": (3, 3), "Lu": (2, 0), "Mlon": (3, 1), "Llat": (2, 0)}.items():
        mat = "B" if name in ("Mlon", "Llat") else "A"
        r, c = ((3, 1) if name == "Mlon" else (2, 0)) if mat == "B" else (r, c)
        val = (B if mat == "B" else A)[r, c]
        params.append({"name": name, "value": val, "free": True})
        pmap.append({"parameter": name, "matrix": mat, "row": r, "col": c, "scale": 1.0})
    cov = None
    if with_cov:
        sd = np.array([0.1, 0.08, 0.05, 2.5, 3.0])
        cov = {"names": [p["name"] for p in params], "matrix": np.diag(sd**2).tolist()}
    return IdentifiedModel(A=A, B=B, C=np.eye(n), D=np.zeros((n, 4)), states=STATES, inputs=INPUTS,
                           outputs=STATES, E=E, structure="standin", source="physical",
                           input_delay_s={k: delay_s for k in INPUTS[:3]},
                           parameters=params, parameter_map=pmap if with_cov else [], covariance=cov)


def lqr_controller(model: IdentifiedModel, rho: float = 1.0, name: str = "lqr") -> LinearController:
    """LQR on the attitude inputs with G from eq. 23 on the attitude outputs (a stand-in design)."""
    B = model.B[:, :3]
    Q = np.diag([10.0, 10.0, 1.0, 1.0, 1.0, 10.0])
    R = rho * np.eye(3)
    P = scipy.linalg.solve_continuous_are(model.A, B, Q, R)
    F = -np.linalg.solve(R, B.T @ P)
    Acl = model.A + B @ F
    Catt = np.zeros((3, len(STATES)))
    for i, s in enumerate(["phi", "theta", "psi"]):
        Catt[i, STATES.index(s)] = 1.0
    G = -np.linalg.inv(Catt @ np.linalg.solve(Acl, B))  # eq. 23
    return LinearController(F=F, states=list(STATES), inputs=INPUTS[:3], G=G, references=["phi", "theta", "psi"],
                            kind="lqr", name=name)
