"""How well the lumped model's frequencies approach the continuous (Euler–Bernoulli) beam's."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from . import _validate as v
from .beam import STIFFNESS_CHOICES, Beam
from .modal import euler_bernoulli_frequencies_hz
from .defaults import MAX_ELEMENTS
from .model import build_model


@dataclass(frozen=True, eq=False)
class FidelityCurves:
    """ratio[stiffness]: (len(n_values), modes) array of f_n(N) / f_EB,n, stiffness in
    STIFFNESS_CHOICES; column k is mode index k. euler_bernoulli_hz: f_EB,n [Hz]."""

    n_values: np.ndarray
    euler_bernoulli_hz: np.ndarray
    ratio: dict[str, np.ndarray]


def fidelity_curves(beam: Beam | None = None, n_values=range(3, 201), modes: int = 3) -> FidelityCurves:
    """f_n(N) / f_EB,n for the lowest `modes` modes and both joint stiffnesses (every N ≥ modes)."""
    beam = Beam() if beam is None else beam
    count = v.integer("modes", modes, 1, MAX_ELEMENTS)
    ns = [v.integer(f"n_values[{i}]", n, count, MAX_ELEMENTS)
          for i, n in enumerate(np.atleast_1d(np.asarray(n_values, dtype=object)))]
    if not ns:
        raise v.ParameterError("n_values must hold at least one N")
    eb = euler_bernoulli_frequencies_hz(beam, count)
    ratio = {}
    for stiffness in STIFFNESS_CHOICES:
        rows = []
        for n in ns:
            model = build_model(beam, n, stiffness)
            lam = sla.eigh(model.K, model.M, eigvals_only=True, subset_by_index=[0, count - 1])
            rows.append(np.sqrt(lam) / (2.0 * np.pi) / eb)
        ratio[stiffness] = np.array(rows)
    return FidelityCurves(n_values=np.array(ns), euler_bernoulli_hz=eb, ratio=ratio)
