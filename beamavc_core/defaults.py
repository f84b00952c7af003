"""The one module of defaults and limits: the paper's values, the beam's physical ranges,
the simulation's defaults. The core, the CLI and the dashboard read them from here.

Ranges are (low, high), both allowed, SI units; indices are 0-based.
"""
from __future__ import annotations

# -- the beam (the paper's geometry; steel, which the paper omits but which reproduces Tab. 1)
LENGTH_M, WIDTH_M, HEIGHT_M = 0.5, 0.04, 0.005
YOUNGS_MODULUS_PA, DENSITY_KG_M3, GRAVITY_M_S2 = 210e9, 7800.0, 9.81
# physical ranges: outside them the model's numbers overflow or lose every digit
BEAM_RANGES = {
    "length_m": (0.01, 100.0),
    "width_m": (1e-3, 10.0),
    "height_m": (1e-4, 1.0),
    "youngs_modulus_pa": (1e6, 1e13),  # rubber-like to beyond diamond
    "density_kg_m3": (1.0, 1e5),
    "gravity_m_s2": (0.0, 1e3),
}

# -- the model
MIN_ELEMENTS, MAX_ELEMENTS = 1, 200
DEFAULT_ELEMENTS = 10

# -- Rayleigh damping C = αM + βK (the paper's values) and what is accepted
ALPHA_PER_S, BETA_S = 0.159, 4.11e-5
ALPHA_RANGE_PER_S, BETA_RANGE_S = (0.0, 1e4), (0.0, 1.0)
XI_RANGE = (0.0, 10.0)  # damping ratios a Rayleigh fit accepts

# -- the paper's Section 5 case: N = 5, sensor r = 5, actuator q = 1, mode 1, σ = 5 1/s
PAPER_N, PAPER_SENSOR, PAPER_ACTUATOR, PAPER_MODE = 5, 4, 0, 0
PAPER_SIGMA_PER_S = 5.0  # ≈ 10 × mode 1's Rayleigh decay rate (0.55 1/s)
PAPER_F_N_M, PAPER_T_N_S_M = 66.8, 20.7  # the gains as printed
PAPER_TAB1_HZ = (26.6, 167, 470, 922, 1522, 2256, 3093, 3965, 4755, 5309)  # N = 10

# -- designs
RATE_RANGE_PER_S = (1e-6, 1e7)  # σ and Ω: outside, not physical for any beam here
GAIN_LIMIT = 1e12  # |F| [N/m], |T| [N s/m]
DESIGN_ON = ("undamped", "damped")  # which receptance the design is made against
DEFAULT_DESIGN_ON = "undamped"  # as the paper

# -- loads and the actuator
LOAD_N = 9.81  # the paper's load: 9.81 N at the free end, released at t = 0
MAX_FORCE_N = 1e6  # |force| of a load case [N] (impulse [N s])
MAX_FREQUENCY_HZ = 1e6
FORCE_LIMIT_RANGE_N = (1e-9, 1e9)  # actuator saturation

# -- simulation (one default for simulate, the closed form, Newmark stepping, CLI, dashboard)
METHODS = ("newmark", "exact")
DEFAULT_METHOD = "newmark"  # as the paper
DT_S = 1e-4
DT_RANGE_S = (1e-7, 1.0)
DURATION_S = 1.0
DURATION_RANGE_S = (1e-3, 1e3)
MAX_SAMPLES = 20_000_000  # time samples × coordinates in one result
STEPPING_BUDGET_S = 10.0  # a saturated (stepped) run estimated to take longer is refused

# -- the dashboard's sliders (a subset of the core's ranges)
DASHBOARD_DURATION_RANGE_S = (0.2, 5.0)
DASHBOARD_DT_RANGE_S = (1e-6, 1e-3)

# -- the real beam, other controllers, the loop delay (issue 10)
BEAM_MIN_MODES = 20  # modes kept of the FE beam: decay of modes 1–10 converged to < 1e-5 1/s
BEAM_MIN_ELEMENTS = 120  # FE elements: modes 1–5 within 2e-7, 1–10 within 3e-6 of Euler–Bernoulli
MAX_FE_ELEMENTS = 400
PLANTS = ("model", "beam")
CONTROLLERS = ("pd", "dvf", "ppf")
PPF_DAMPING = 0.3  # PPF filter damping ratio ζ_f by default
PPF_STATIC_SHARE = 0.5  # PPF's gain rule stays below this share of 1/|H_rq(0)|
DELAY_RANGE_S = (0.0, 1.0)  # loop delay τ
DASHBOARD_DELAY_RANGE_S = (0.0, 0.005)  # the dashboard's τ slider [s]
MATERIAL_SPREAD = 0.05  # ±5 % in E and ρ for the robustness readout
