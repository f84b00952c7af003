"""beamavc_core: the numerical core of the beamavc laboratory (no UI).

Lumped model (eqs. 1–8), modes (eq. 14), Rayleigh damping, receptance (eqs. 15–16),
PD design by partial pole placement (eqs. 23–25), closed loop (eq. 28), simulation.
Indices are 0-based; the paper's 1-based numbers exist only in `numbering`.
"""
from . import defaults
from ._validate import BeamAVCError, DesignError, ParameterError, ParameterTypeError
from .beam import Beam
from .closed_loop import ClosedLoop, closed_loop
from .damping import Rayleigh
from .design import PDDesign, design_pd
from .export import design_to_json, lab_state, load_lab_state, modal_csv, simulation_csv, simulation_csv_pieces
from .fidelity import FidelityCurves, fidelity_curves
from .modal import ModalResult, euler_bernoulli_frequencies_hz, modal_analysis
from .model import LumpedModel, build_model
from .placement import PlacementMap, placement_map
from .receptance import (Margins, closed_loop_ss, frequency_response, loop_margins, open_loop_ss,
                         receptance)
from .region import StabilityRegion, default_ranges, stability_region
from .scenario import Scenario
from .simulate import ClosedFormResponse, SimulationResult, closed_form_response, simulate
from .statics import euler_bernoulli_tip_deflection_m, self_weight_deflection, tip_force_deflection

__all__ = [
    "defaults",
    "BeamAVCError", "DesignError", "ParameterError", "ParameterTypeError", "Beam", "ClosedLoop",
    "closed_loop", "Rayleigh", "PDDesign", "design_pd", "ModalResult",
    "euler_bernoulli_frequencies_hz", "modal_analysis", "LumpedModel", "build_model", "Margins",
    "closed_loop_ss", "frequency_response", "loop_margins", "open_loop_ss", "receptance",
    "self_weight_deflection", "tip_force_deflection", "euler_bernoulli_tip_deflection_m", "Scenario",
    "ClosedFormResponse",
    "SimulationResult", "closed_form_response", "simulate", "PlacementMap", "placement_map",
    "StabilityRegion", "default_ranges", "stability_region", "FidelityCurves", "fidelity_curves",
    "design_to_json", "lab_state", "load_lab_state", "modal_csv", "simulation_csv", "simulation_csv_pieces",
]
