"""The paper's Tab. 1 and Section 5 design reproduced beside the published values."""
from __future__ import annotations

import numpy as np

from . import defaults as D
from .beam import Beam
from .closed_loop import closed_loop
from .damping import Rayleigh
from .design import design_pd
from .modal import modal_analysis
from .model import build_model
from .numbering import mode_list, to_paper

PAPER_TAB1_HZ, PAPER_SIGMA_PER_S = D.PAPER_TAB1_HZ, D.PAPER_SIGMA_PER_S
PAPER_SECTION5 = {"n": D.PAPER_N, "sensor": D.PAPER_SENSOR, "actuator": D.PAPER_ACTUATOR,
                  "mode": D.PAPER_MODE, "F": D.PAPER_F_N_M, "T": D.PAPER_T_N_S_M}


def paper_report(beam: Beam | None = None, damping: Rayleigh | None = None) -> str:
    """A plain-text table: our numbers, the paper's, and the differences."""
    beam = Beam() if beam is None else beam
    damping = Rayleigh() if damping is None else damping
    modes = modal_analysis(build_model(beam, 10))
    lines = ["Tab. 1 — modal frequencies, N = 10 (steel E = 210 GPa, rho = 7800 kg/m3)",
             f"{'mode':>4} {'beamavc Hz':>11} {'paper Hz':>9} {'diff %':>7}"]
    for i, paper in enumerate(PAPER_TAB1_HZ):
        ours = modes.f_hz[i]
        lines.append(f"{to_paper(i):>4} {ours:>11.1f} {paper:>9.1f} {100 * (ours / paper - 1):>+7.2f}")
    p = PAPER_SECTION5
    m5 = modal_analysis(build_model(beam, p["n"]))
    lines += ["", f"Section 5 — PD design, N = 5, sensor r = 5, actuator q = 1, mode 1, "
              f"sigma = {PAPER_SIGMA_PER_S:g} 1/s, Omega = omega_1",
              f"{'design on':>10} {'F':>8} {'paper F':>8} {'diff %':>7} {'T':>8} {'paper T':>8} {'diff %':>7}"]
    for label in D.DESIGN_ON:
        d = design_pd(m5, damping, sensor=p["sensor"], actuator=p["actuator"], mode=p["mode"],
                      sigma_per_s=PAPER_SIGMA_PER_S, design_on=label)
        lines.append(f"{label:>10} {d.F:>8.2f} {p['F']:>8.1f} {100 * (d.F / p['F'] - 1):>+7.2f} "
                     f"{d.T:>8.2f} {p['T']:>8.1f} {100 * (d.T / p['T'] - 1):>+7.2f}")
    cl = closed_loop(m5, damping, sensor=p["sensor"], actuator=p["actuator"], F=p["F"], T=p["T"])
    lines += ["", f"The paper's F = {p['F']:g}, T = {p['T']:g} in the closed loop (eq. 28), per mode:",
              f"{'mode':>4} {'sigma open':>11} {'sigma closed':>13} {'undamped loop':>14}"]
    for i in range(m5.n):
        lines.append(f"{to_paper(i):>4} {cl.sigma_open[i]:>11.3f} {cl.sigma_closed[i]:>13.3f} "
                     f"{cl.sigma_closed_undamped[i]:>14.3f}")
    verdict = "stable" if cl.stable else f"UNSTABLE, growing: {mode_list(cl.unstable_modes)}"
    lines += [f"with Rayleigh damping: {verdict}",
              f"without damping, growing (spillover): {mode_list(cl.unstable_modes_undamped)}",
              f"mode 1 pole: {cl.damped.mode_poles[0].real:.3f} {cl.damped.mode_poles[0].imag:+.3f}j"
              f" (target -{PAPER_SIGMA_PER_S:g} + {np.real(m5.omega_rad_s[0]):.3f}j)"]
    return "\n".join(lines)
