"""The structured closed-loop eigensolver (`beamavc_core.secular`) beside LAPACK and beside the
solver of another revision (`--baseline`, default main), in one run.

    python benchmarks/bench_eigen.py [--quick] [--designs 1000] [--baseline REV] [--map-sizes 50 100]
                                     [--cpu-time] [--json PATH]

1. All 2N poles and eigenvectors of the mode-1 design (tip sensor, root actuator, σ = 5/s) at
   N = 10, 50, 100, 200, undamped and with Rayleigh damping: scipy.linalg.eig on the dense matrix,
   the baseline's path (its secular.loop_spectrum, LAPACK where that returns nothing — as its
   state.structured_eigensystem does), and today's state.structured_eigensystem.
2. Random designs (design_pd at random r, q, mode, σ, Ω — some Ω next to another mode's
   frequency — and non-collocated loops with large random gains), N = 5 … 200, half with
   Rayleigh damping: both revisions' secular.loop_spectrum (no small-N cutover) against LAPACK,
   matched one-to-one, and against a Newton refinement of the secular equation in extended
   precision (np.clongdouble); fallbacks (no result: the caller uses LAPACK) and median times per
   N and damping.
3. Placement map (mode 1, σ = 5/s, Rayleigh, 2 workers): structured vs dense.

Times are wall-clock medians (--cpu-time: this process's CPU time, steadier on a shared machine;
sections 1 and 2 only); in section 1 LAPACK on its own, the two structured solvers in turns, and
again each right after a LAPACK call (`timed`: cold caches, as in the rotation used before); in
section 2 the two revisions take turns at going first; the machine may be shared — compare within
one run.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import time
from collections import defaultdict
from functools import partial

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402
from scipy.optimize import linear_sum_assignment  # noqa: E402

from beamavc_core import (DesignError, Rayleigh, build_model, design_pd, modal_analysis,  # noqa: E402
                          placement_map, secular, state)
from beamavc_core.damping import modal_decay  # noqa: E402

AIM_MS_N200 = 5.0
AIM_RTOL = 1e-10
AIM_MAP_S = {50: 0.2, 100: 3.0, 200: 30.0}


def load_baseline(rev):
    """beamavc_core/secular.py as of git revision rev, as a module beside today's."""
    text = subprocess.run(["git", "show", f"{rev}:beamavc_core/secular.py"], cwd=ROOT, check=True,
                          capture_output=True, text=True).stdout
    spec = importlib.util.spec_from_loader("beamavc_core._secular_baseline", loader=None)
    mod = importlib.util.module_from_spec(spec)
    mod.__package__ = "beamavc_core"  # its relative imports resolve to today's package
    exec(compile(text, f"{rev}:beamavc_core/secular.py", "exec"), mod.__dict__)
    return mod


clock = time.perf_counter  # time.process_time with --cpu-time


def timed(fns, repeat, budget_s=15.0):
    """Median time of each of fns, called in turn (one round each, `repeat` rounds within the
    budget): on a shared machine, load changes hit all of them alike. The rounds alternate
    between the list's order and its first followed by the others reversed: two or three take
    turns right after each other equally often, and [LAPACK, a, LAPACK, b] calls a and b each
    right after LAPACK. A solver called right after LAPACK (which flushes the caches) took ~1.35×
    as long (the same solver as baseline and today, undamped N = 200), and a rotation of
    [LAPACK, baseline, today] (each round one later in the list, used before) put the baseline
    after LAPACK in 2 rounds of 3, today in 1: equal code gave 7.06 vs 5.69 ms (N = 200, Rayleigh).
    So the structured solvers are timed in turns, and apart right after LAPACK."""
    times = [[] for _ in fns]
    forward = list(range(len(fns)))
    orders = (forward, forward[:1] + forward[:0:-1])
    rounds = 0
    while len(times[0]) < repeat and sum(map(sum, times)) < budget_s:
        for i in orders[rounds % 2]:
            t0 = clock()
            fns[i]()
            times[i].append(clock() - t0)
        rounds += 1
    return [statistics.median(kept) for kept in times]


def once(fn):
    t0 = clock()
    out = fn()
    return out, clock() - t0


def refine(z, omega, sigma, res, F, T, steps=3):
    """Newton on g_h in extended precision from roots z (the independent arbiter)."""
    L = np.clongdouble
    a, b = secular.open_loop_roots(omega, sigma)
    a, b, res, F, T, z = a.astype(L), b.astype(L), res.astype(L), L(F), L(T), z.astype(L)
    rows = np.arange(z.size)
    for _ in range(steps):
        P = (z[:, None] - a) * (z[:, None] - b)
        inv = 1 / P
        h = np.argmax(np.abs(inv), axis=1)
        Ph, dPh = P[rows, h], 2 * z - (a[h] + b[h])
        inv[rows, h] = 0
        q = res * inv
        S, dS = q.sum(1), -(q * (2 * z[:, None] - (a + b)) * inv).sum(1)
        R = F + T * z
        base = res[h] + Ph * S
        g = Ph + R * base
        dg = dPh + T * base + R * (dPh * S + Ph * dS)
        z = z - np.where(dg != 0, g / dg, 0)
    return z.astype(complex)


def matched_rel(lam, ref):
    cost = np.abs(lam[:, None] - ref[None, :])
    i, j = linear_sum_assignment(cost)
    return cost[i, j] / np.abs(ref[j]), lam[i], ref[j]


def baseline_path(base, md, damping, r, q, F, T):
    """The baseline revision's state.structured_eigensystem: its solver, LAPACK if that fails."""
    w = md.omega_rad_s
    lam, X, _ = base.loop_spectrum(w, modal_decay(w, damping), md.shapes[r], md.shapes[q], F, T)
    if lam is None:
        return sla.eig(state.closed_loop_matrix(md, damping, r, q, F, T), check_finite=False)
    return lam, X


# ---------------------------------------------------------------- 1. one loop, all poles + vectors
def bench_single(sizes, repeat, base):
    rows = []
    for n in sizes:
        md = modal_analysis(build_model(n=n))
        des = design_pd(md, sensor=n - 1, actuator=0, mode=0, sigma_per_s=5.0)
        for damping in (None, Rayleigh()):
            A = state.closed_loop_matrix(md, damping, n - 1, 0, des.F, des.T)
            w = md.omega_rad_s
            *_, why = secular.loop_spectrum(w, modal_decay(w, damping), md.shapes[n - 1], md.shapes[0], des.F, des.T)
            eig = partial(sla.eig, A, check_finite=False)
            old_fn = partial(baseline_path, base, md, damping, n - 1, 0, des.F, des.T)
            new_fn = partial(state.structured_eigensystem, md, damping, n - 1, 0, des.F, des.T)
            dense, = timed([eig], repeat)
            old, new = timed([old_fn, new_fn], repeat)  # in turns
            _, old_cold, _, new_cold = timed([eig, old_fn, eig, new_fn], repeat)  # each right after LAPACK
            route = ("LAPACK (N < secular.DENSE_BELOW_N)" if n < secular.DENSE_BELOW_N
                     else "structured" if why is None else f"LAPACK ({why})")
            rows.append(dict(n=n, damped=damping is not None, dense_ms=1e3 * dense, baseline_ms=1e3 * old,
                             structured_ms=1e3 * new, baseline_after_lapack_ms=1e3 * old_cold,
                             structured_after_lapack_ms=1e3 * new_cold, route=route))
    return rows


# ---------------------------------------------------------------- 2. accuracy over random designs
def random_loop(rng, md):
    """(r, q, F, T, kind): a random design, or a random large non-collocated loop."""
    n, w = md.n, md.omega_rad_s
    r, q = int(rng.integers(n)), int(rng.integers(n))
    if rng.random() < 0.6:
        d = int(rng.integers(min(3, n)))
        sigma = float(10 ** rng.uniform(0, 2.7))
        omega = None
        if rng.random() < 0.4 and n > 1:  # next to another mode's frequency
            other = d + 1 if d + 1 < n else d - 1
            omega = float(w[other] * (1 + rng.choice([-1, 1]) * 10 ** rng.uniform(-4, -2)))
        try:
            des = design_pd(md, sensor=r, actuator=q, mode=d, sigma_per_s=sigma, omega_rad_s=omega)
            return r, q, des.F, des.T, "design"
        except DesignError:
            pass
    q = (r + 1 + int(rng.integers(n - 1))) % n if n > 1 else r
    F = float(rng.choice([-1, 1]) * 10 ** rng.uniform(2, 6))
    T = float(rng.choice([-1, 1]) * 10 ** rng.uniform(0, 3))
    return r, q, F, T, "large non-collocated"


def bench_accuracy(count, base, seed=1):
    rng = np.random.default_rng(seed)
    sizes, weights = [5, 10, 20, 30, 50, 100, 200], [0.2, 0.2, 0.2, 0.15, 0.13, 0.1, 0.02]
    cache = {}
    keys = ("vs_lapack", "vs_ref", "baseline_vs_lapack", "lapack_vs_ref")
    worst, where = dict.fromkeys(keys, 0.0), {}
    verdict = dict(agree=0, lapack_off=0, unexplained=0)
    groups = defaultdict(lambda: dict(designs=0, fallbacks=0, baseline_fallbacks=0, why=defaultdict(int),
                                      lapack_s=[], baseline_s=[], new_s=[], worst=dict.fromkeys(keys, 0.0)))
    for index in range(count):
        n = int(rng.choice(sizes, p=weights))
        md = cache.setdefault(n, modal_analysis(build_model(n=n)))
        damping = Rayleigh() if rng.random() < 0.5 else None
        r, q, F, T, kind = random_loop(rng, md)
        w = md.omega_rad_s
        sigma = modal_decay(w, damping)
        g = groups[(n, damping is not None)]
        g["designs"] += 1
        solves = [lambda: secular.loop_spectrum(w, sigma, md.shapes[r], md.shapes[q], F, T),
                  lambda: base.loop_spectrum(w, sigma, md.shapes[r], md.shapes[q], F, T)]
        first = index % 2  # which runs right after the last loop's LAPACK and refinement: each in turn
        timings = {k: once(solves[k]) for k in (first, 1 - first)}
        (lam, _, why), t_new = timings[0]
        (old, _, _), t_old = timings[1]
        (ref, _), t_lapack = once(lambda: sla.eig(state.closed_loop_matrix(md, damping, r, q, F, T),
                                                  check_finite=False))
        g["lapack_s"].append(t_lapack)
        g["new_s"].append(t_new + (t_lapack if lam is None else 0.0))  # a fallback costs both
        g["baseline_s"].append(t_old + (t_lapack if old is None else 0.0))
        g["baseline_fallbacks"] += old is None
        vals = {}
        if old is not None:
            vals["baseline_vs_lapack"] = matched_rel(old, ref)[0].max()
        if lam is None:
            g["fallbacks"] += 1
            g["why"][why] += 1
        else:
            rel, got, lap = matched_rel(lam, ref)
            best = refine(got, w, sigma, md.shapes[r] * md.shapes[q], F, T)
            vals.update(vs_lapack=rel.max(), vs_ref=np.max(np.abs(got - best) / np.abs(best)),
                        lapack_vs_ref=np.max(np.abs(lap - best) / np.abs(best)))
            # within AIM_RTOL of LAPACK; else LAPACK's own error (it is off the refinement, today is not); else neither
            verdict["agree" if vals["vs_lapack"] <= AIM_RTOL else "lapack_off"
                    if vals["vs_ref"] <= AIM_RTOL < vals["lapack_vs_ref"] else "unexplained"] += 1
        for key, val in vals.items():
            g["worst"][key] = max(g["worst"][key], float(val))
            if val > worst[key]:
                worst[key] = float(val)
                where[key] = dict(n=n, damped=damping is not None, r=r, q=q, F=F, T=T, kind=kind)
    rows = []
    for (n, damped), g in sorted(groups.items()):
        rows.append(dict(n=n, damped=damped, designs=g["designs"], fallbacks=g["fallbacks"],
                         baseline_fallbacks=g["baseline_fallbacks"], why=dict(g["why"]),
                         lapack_ms=1e3 * statistics.median(g["lapack_s"]),
                         baseline_ms=1e3 * statistics.median(g["baseline_s"]),
                         new_ms=1e3 * statistics.median(g["new_s"]), worst=g["worst"]))
    return dict(designs=count, fallbacks=sum(r["fallbacks"] for r in rows),
                baseline_fallbacks=sum(r["baseline_fallbacks"] for r in rows), worst=worst, worst_case=where,
                verdict=verdict, groups=rows)


# ---------------------------------------------------------------- 3. placement map
def bench_map(sizes, dense_up_to):
    rows = []
    for n in sizes:
        md = modal_analysis(build_model(n=n))
        row = dict(n=n)
        for label, dense in (("structured", False), ("dense", True)):
            if dense and n > dense_up_to:
                continue
            state.DENSE = dense
            f0 = secular.FALLBACKS
            t0 = time.perf_counter()
            pm = placement_map(md, Rayleigh(), mode=0, sigma_per_s=5.0, workers=2)
            row[f"{label}_s"] = time.perf_counter() - t0
            row[f"{label}_abscissa"] = pm.spectral_abscissa
            if not dense:
                row["dense_loops"] = secular.FALLBACKS - f0
        state.DENSE = False
        if "dense_abscissa" in row:
            row["max_abscissa_diff"] = float(np.max(np.abs(row["dense_abscissa"] - row["structured_abscissa"])))
        row.pop("dense_abscissa", None)
        row.pop("structured_abscissa")
        rows.append(row)
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer designs and repeats")
    p.add_argument("--designs", type=int, default=1000)
    p.add_argument("--baseline", default="main", help="git revision whose secular.py runs beside today's")
    p.add_argument("--map-sizes", type=int, nargs="*", default=[50, 100])
    p.add_argument("--map-dense-up-to", type=int, default=50, help="largest N for the dense map")
    p.add_argument("--cpu-time", action="store_true", help="time sections 1 and 2 by this process's CPU time")
    p.add_argument("--json", metavar="PATH")
    args = p.parse_args()
    global clock
    clock = time.process_time if args.cpu_time else time.perf_counter
    designs = min(args.designs, 100) if args.quick else args.designs
    base = load_baseline(args.baseline)
    load = os.getloadavg()
    print(f"bench_eigen — load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, {os.cpu_count()} CPUs, "
          f"BLAS threads {os.environ['OPENBLAS_NUM_THREADS']}; baseline: {args.baseline}; "
          f"{'CPU' if args.cpu_time else 'wall-clock'} time")
    single = bench_single([10, 50, 100, 200], 5 if args.quick else 11, base)
    print("\n1. All 2N poles and eigenvectors, mode-1 design (tip sensor, root actuator, σ = 5/s) [ms, median]")
    print(f"{'N':>4} {'damping':>8} {'LAPACK eig':>11} {'baseline':>9} {'today':>8} {'LAPACK/today':>13} "
          f"{'baseline/today':>15} {'after LAPACK: baseline / today':>31}  today's route")
    for r in single:
        cold = f"{r['baseline_after_lapack_ms']:.2f} / {r['structured_after_lapack_ms']:.2f}"
        print(f"{r['n']:>4} {'Rayleigh' if r['damped'] else 'none':>8} {r['dense_ms']:11.2f} {r['baseline_ms']:9.2f} "
              f"{r['structured_ms']:8.2f} {r['dense_ms'] / r['structured_ms']:13.2f} "
              f"{r['baseline_ms'] / r['structured_ms']:15.2f} {cold:>31}  {r['route']}")
    for key, when in (("structured_ms", "in turns with the baseline"),
                      ("structured_after_lapack_ms", "right after LAPACK")):
        n200 = [r[key] for r in single if r["n"] == 200]
        print(f"   aim at N = 200: ≤ {AIM_MS_N200:g} ms, {when}: {'PASS' if max(n200) <= AIM_MS_N200 else 'FAIL'}")
    acc = bench_accuracy(designs, base)
    print(f"\n2. {acc['designs']} random loops, secular.loop_spectrum of both revisions (no cutover): fallbacks to "
          f"LAPACK baseline {acc['baseline_fallbacks']}, today {acc['fallbacks']}")
    print(f"{'N':>4} {'damping':>8} {'loops':>6} {'fallbacks':>10} {'LAPACK eig':>11} {'baseline':>9} {'today':>8} "
          f"{'worst rel Δ vs LAPACK':>22} {'vs ext. precision':>18} {'LAPACK vs ext.':>15}")
    print(f"{'':>20} {'base/today':>10} {'median ms':>11} {'ms':>9} {'ms':>8} {'base / today':>22} "
          f"{'today':>18} {'':>15}")
    for r in acc["groups"]:
        wst = r["worst"]
        print(f"{r['n']:>4} {'Rayleigh' if r['damped'] else 'none':>8} {r['designs']:>6} "
              f"{r['baseline_fallbacks']:>4}/{r['fallbacks']:<5} {r['lapack_ms']:11.2f} {r['baseline_ms']:9.2f} "
              f"{r['new_ms']:8.2f} {wst['baseline_vs_lapack']:10.1e} / {wst['vs_lapack']:<9.1e} "
              f"{wst['vs_ref']:18.1e} {wst['lapack_vs_ref']:15.1e}")
        if r["why"]:
            print(f"{'':>20} today's failed checks: {r['why']}")
    for key, label in (("vs_lapack", "today vs LAPACK"), ("baseline_vs_lapack", "baseline vs LAPACK"),
                       ("vs_ref", "today vs extended precision"), ("lapack_vs_ref", "LAPACK vs extended precision")):
        print(f"   worst relative pole difference, {label:<29} {acc['worst'][key]:.2e}   "
              f"{acc['worst_case'].get(key, '')}")
    v = acc["verdict"]
    print(f"   today within {AIM_RTOL:g} of LAPACK in {v['agree']} of {sum(v.values())} loops; LAPACK itself more "
          f"than {AIM_RTOL:g} off the extended-precision refinement (today within it) in {v['lapack_off']}; "
          f"neither in {v['unexplained']}")
    print(f"   aim: today within {AIM_RTOL:g} of LAPACK or, where LAPACK is not, of the refinement: "
          f"{'PASS' if v['unexplained'] == 0 and acc['fallbacks'] == 0 else 'FAIL'}")
    maps = bench_map(args.map_sizes, args.map_dense_up_to) if args.map_sizes else []
    if maps:
        print("\n3. Placement map, mode 1, σ = 5/s, Rayleigh, 2 workers [s]")
        print(f"{'N':>4} {'structured':>11} {'dense':>9} {'LAPACK loops':>13} {'max |Δ abscissa|':>17}  aim")
        for r in maps:
            dense = f"{r['dense_s']:9.3f}" if "dense_s" in r else f"{'—':>9}"
            diff = f"{r['max_abscissa_diff']:17.2e}" if "max_abscissa_diff" in r else f"{'—':>17}"
            aim = AIM_MAP_S.get(r["n"])
            verdict = "" if aim is None else f"≤ {aim:g} s: {'PASS' if r['structured_s'] <= aim else 'FAIL'}"
            print(f"{r['n']:>4} {r['structured_s']:11.3f} {dense} {r['dense_loops']:13d} {diff}  {verdict}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(load_average=load, single=single, accuracy=acc, maps=maps), f, indent=2)
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
