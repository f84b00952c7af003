"""Cost estimates of the expensive requests, made before they run, and the budget they must fit.

Coefficients are rough fits on this project's 2-core machine with one BLAS thread (seconds);
they only decide "run with a progress bar" versus "refuse with a message", so a factor of two
does not matter. Downloads are also sized in bytes before anything is computed.
"""

from __future__ import annotations

HEAVY_BUDGET_S = 20.0  # above this an expensive request is refused (one worker serves every browser)
DOWNLOAD_MAX_BYTES = 16 * 2**20  # a larger file is refused before it is computed
UPLOAD_MAX_BYTES = 2**20  # a design file is a few kB
UPLOAD_MAX_PER_CONNECTION = 8 * 2**20  # declared bytes of every upload of one browser together
UPLOAD_TIMEOUT_S = 60.0  # an upload not finished by then is dropped

_MAP_S_PER_N3 = 7e-7  # placement map: N(N+1)/2 designs, each loop's rightmost poles certified by a line's
#   winding count (CPU, one worker, 2026-12-22: 0.12 s at N = 50, 0.54 s at 100, 3.8 s at 200)
_PEAK_MAP_S_PER_N5 = 2e-8  # with the peak force (N ≤ 30): every loop's eigenvectors by LAPACK, ≈ N⁵
_REGION_S_PER_POINT = 5e-4  # one grid point: all 2N poles and eigenvectors, mode labels …
_REGION_S_PER_POINT_N = 4e-5  # … and its O(N) part (0.43 ms a point at N = 10, 1.3 at 30, 3.0 at 100, 7.7 at 200)
_CONTROLLERS_S_PER_N3 = 2.2e-6  # gain rules, both plants, margins: ~50 eigensystems of (2N)³ (17 s at N = 200)
_CONTROLLERS_S = 0.5  # the real beam's FE model and its 20 modes, at any N
BEAM_MAP_S = 2.0  # the N × stiffness map, N = 1…40: 80 designs, each judged on the real beam
_CSV_BYTES_PER_NUMBER = 16  # repr(float) and a comma: 488 MB for 5·10⁶ rows × 6 columns
_CSV_S_PER_NUMBER = 5e-6  # formatting dominates: 156 s for 3·10⁷ numbers


def map_s(n: int, peak_force: bool) -> float:
    """Seconds for a placement map at N elements (with the peak-force map: LAPACK for every loop)."""
    if peak_force:
        return _PEAK_MAP_S_PER_N5 * n ** 5
    return _MAP_S_PER_N3 * n ** 3


def region_s(n: int, points: int) -> float:
    """Seconds for a points × points stability region at N elements (eigenvectors included)."""
    return points * points * (_REGION_S_PER_POINT + _REGION_S_PER_POINT_N * n)


def controllers_s(n: int) -> float:
    """Seconds for the Robust tab's controller comparison and margins at N elements (at most
    ~18 s at N = 200: within HEAVY_BUDGET_S for every N, so it is never refused)."""
    return _CONTROLLERS_S + _CONTROLLERS_S_PER_N3 * n ** 3


def simulation_csv(n: int, duration_s: float, dt_s: float) -> tuple[int, float]:
    """(bytes, seconds) of a simulation CSV: one row of N + 2 numbers per time step."""
    numbers = (int(duration_s / dt_s) + 2) * (n + 2)
    return _CSV_BYTES_PER_NUMBER * numbers, _CSV_S_PER_NUMBER * numbers


def smallest_csv_dt_s(n: int, duration_s: float) -> float:
    """The smallest Newmark step whose simulation CSV fits DOWNLOAD_MAX_BYTES (for the message)."""
    rows = DOWNLOAD_MAX_BYTES / (_CSV_BYTES_PER_NUMBER * (n + 2))
    return duration_s / max(rows - 2, 1.0)
