"""The one stability definition, for every loop the core reports on.

A pole s grows when Re s > RTOL·|s| and is marginal (on the jω axis, to rounding) when
|Re s| ≤ RTOL·|s|. A loop is *stable* when no pole grows: marginal poles (an undamped mode
the controller does not touch rings forever, neither growing nor decaying) are stable but
listed as marginal; *asymptotically stable* means every pole decays (Re s < −RTOL·|s|).
"""
from __future__ import annotations

import numpy as np

RTOL = 1e-9  # rounding of eigenvalues relative to their size


def growing(poles) -> np.ndarray:
    """Which poles lie in the right half-plane beyond rounding."""
    p = np.asarray(poles)
    return p.real > RTOL * np.abs(p)


def marginal(poles) -> np.ndarray:
    """Which poles lie on the jω axis to rounding (including s = 0)."""
    p = np.asarray(poles)
    return np.abs(p.real) <= RTOL * np.abs(p)


def stable(poles, axis=-1) -> np.ndarray:
    """No pole grows (along `axis`: one verdict per loop of a stack)."""
    return ~np.any(growing(poles), axis=axis)


class Verdict:
    """Mixin for a result with a `poles` array [1/s]: its rightmost Re s and the verdict."""

    poles: np.ndarray

    @property
    def spectral_abscissa(self) -> float:
        return float(self.poles.real.max())

    @property
    def stable(self) -> bool:
        """No pole grows."""
        return bool(stable(self.poles))
