"""Probe: would an explicit scheme make the catenary cheap enough (issue 11, item 2)?

    python scripts/explicit_scheme_probe.py --el 0.25 --r 0.5     # Courant fraction r of the stable step
    python scripts/explicit_scheme_probe.py --el 0.25 --r 0.9

The catenary by central differences (Newmark β = 0, γ = 1/2) on a lumped mass matrix
(``consistent_mass_fraction = 0``: the only mass matrix that makes the step explicit), its
Rayleigh damping with the predicted velocity v + h a, the dropper forces (MI's compensating
forces) explicit; the pantograph by the trapezoidal rule against the wire displacement, which
the explicit step knows before the contact force.  A step would then be a banded product, no
solve.  The run starts from the usual static equilibrium; the statistics are compared with the
converged limit of docs/verification.md §7.1.  A probe of accuracy only (plain numpy, not the
product's solver): benchmarks/README.md, "Discretisation: accuracy against cost", quotes it.
"""
import sys, time, argparse
from dataclasses import replace
import numpy as np
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from scenarios.scenario import load_scenario
from simulation.case import pantograph_runs, end_time, solver_options
from simulation.summary import summarize
from catenary_model.discretise import discretise
from catenary_model.monolithic import _Pantographs, contact_step
from catenary_model.solver import CatenaryIntegrator
from catenary_model.droppers import DropperSet
from catenary_model import banded
from numerics.newmark import coefficients, static_coefficients
from numerics.run_result import RunResult
from numerics.kinematics import on_line

ap = argparse.ArgumentParser()
ap.add_argument("--el", type=float, default=0.25)
ap.add_argument("--h", type=float, default=None)
ap.add_argument("--r", type=float, default=0.9, help="h = r * l_min / c")
ap.add_argument("--mu", type=float, default=0.0)
ap.add_argument("--scenario", default="en50318_300")
ap.add_argument("--local", action="store_true")
a = ap.parse_args()
from scenarios.scenario import scenario_path
sc = load_scenario(scenario_path(a.scenario))
design = replace(sc.catenary, element_length=a.el, consistent_mass_fraction=a.mu, local_deflection=a.local)
sysm = discretise(design)
n = sysm.n_dof
M = sysm.M
assert np.all(M[1:] == 0), "mass not diagonal"
m = M[0].copy()
# omega_max (explicit: M^-1 K); power iteration
K = sysm.K
def Kq(q):
    return banded.matvec(K, q) + sysm.ea_coefficient * sysm.ea_vector * (sysm.ea_vector @ q)
x = np.random.default_rng(0).standard_normal(n)
for _ in range(300):
    y = Kq(x) / m; lam = np.linalg.norm(y) / np.linalg.norm(x); x = y / np.linalg.norm(y)
wmax = np.sqrt(lam)
h = a.h if a.h else a.r * 2.0 / wmax
print(f"n_dof {n}, omega_max {wmax:.1f}, h_crit {2/wmax*1e3:.4f} ms, h {h*1e3:.4f} ms", flush=True)
opts = replace(solver_options(sc), h=h)
runs = pantograph_runs(sc)
P = len(runs)
dr = sysm.design.droppers
D = DropperSet(sysm.dropper_dof_m, sysm.dropper_dof_c, sysm.dropper_k, sysm.dropper_R0, dr.kappa, dr.law)
cat = CatenaryIntegrator(sysm, replace(opts, beta=0.25))
pan = _Pantographs(runs)
motions = [r.motion for r in runs]
x_lo, x_hi = float(sysm.wire_x[0]), float(sysm.wire_x[-1])
t_end = end_time(sc)
nt = int(round(t_end / h)) + 1
sc0 = static_coefficients()
xs = np.array([mm.position(0.0) for mm in motions])
on = [int(j) for j in np.flatnonzero(on_line(xs, x_lo, x_hi))]
q, info, parts = contact_step(sysm, cat, pan, runs, on, [xs[J] for J in on], sc0, np.zeros(n), replace(opts, algorithm="MK", beta=0.25))
pan.advance(sc0, on, parts, static=True)
F = np.zeros(P); F[on] = info.forces
def accel(q, v, F, xs):
    f = np.zeros(n)
    for J in range(P):
        if F[J] != 0.0:
            f += F[J] * sysm.wire_vector(xs[J])
    fnl, _ = D.compensating_forces(q, n)
    return (f + fnl - Kq(q) - banded.matvec(sysm.C, v)) / m
v = np.zeros(n)
acc = accel(q, v, F, xs)
print("static residual accel max", np.abs(acc).max())
cp = coefficients(h, 0.25, 0.5)   # pantograph: trapezoidal
out_F = np.full((P, nt), np.nan); out_x = np.zeros((P, nt)); out_zh = np.zeros((P, nt)); out_zw = np.full((P, nt), np.nan)
upl = np.zeros((len(sysm.support_x), nt)); slack_n = np.zeros(nt, int)
def rec(k, xs, F):
    out_x[:, k] = xs
    for J in on:
        out_F[J, k] = F[J]; out_zh[J, k] = pan.z[J][0]; out_zw[J, k] = sysm.wire_vector(xs[J]) @ q
    d = sysm.support_dof_c
    upl[:, k] = np.where(d >= 0, q[np.maximum(d, 0)], 0.0)
rec(0, xs, F)
t0 = time.perf_counter()
for k in range(1, nt):
    t = k * h
    q_new = q + h * v + 0.5 * h * h * acc
    v_pred = v + h * acc
    xs = np.array([mm.position(t) for mm in motions])
    pan.speeds = [mm.speed_at(t) for mm in motions]
    on = [int(j) for j in np.flatnonzero(on_line(xs, x_lo, x_hi))]
    Fn = np.zeros(P)
    for J in range(P):
        if J not in on:
            pan.reset(J); continue
        d = runs[J].design
        Nv = sysm.wire_vector(xs[J])
        zw = Nv @ q_new
        zw_dot_pred = Nv @ v_pred   # contact damping: predicted wire velocity
        z0, zF = pan.prediction(J, cp)
        p, wp = z0[0], -zF[0]
        # contact: F = Fs + ks (zh - zw) + cs (zh_dot - zw_dot); zh = p - wp F; zh_dot via trapezoid
        keff = d.contact_stiffness + cp.a1 * d.contact_damping
        hist = -cp.a1 * pan.z[J][0] - cp.a4 * pan.v[J][0] - cp.a5 * pan.a[J][0]   # zh_dot = a1 zh + hist
        g0 = d.static_force + d.contact_stiffness * (p - zw) + d.contact_damping * (cp.a1 * p + hist - zw_dot_pred)
        FJ = g0 / (1.0 + keff * wp) if g0 > 0 else 0.0
        parts[J] = ((z0, zF), FJ); Fn[J] = FJ
    pan.advance(cp, on, parts)
    acc_new = accel(q_new, v_pred, Fn, xs)
    v = v + 0.5 * h * (acc + acc_new)
    q, acc = q_new, acc_new
    rec(k, xs, Fn)
wall = time.perf_counter() - t0
r = RunResult(mode="monolithic", t=np.arange(nt) * h, x=out_x, force=out_F, z_head=out_zh, z_wire=out_zw,
              uplift=upl, support_x=sysm.support_x, iterations=np.ones(nt, int), wall_time=wall,
              slack_count=slack_n, details={"options": opts, "system": sysm, "pantographs": runs})
s = summarize(sc, r)
p0 = s["pantographs"][0]
# the converged limits of docs/verification.md §7.1 (300 km/h) and benchmarks/README.md (250 km/h)
lim = dict(std=35.570, max=213.47, min=49.53, up=63.395) if a.scenario == "en50318_300" else dict(std=30.111, max=188.407, min=54.874, up=54.649)
print(f"el {a.el} h {h*1e3:.4f} ms: sigma {p0['std_force_N']:.3f} ({100*(p0['std_force_N']/lim['std']-1):+.2f} %) "
      f"max {p0['max_force_N']:.2f} ({p0['max_force_N']-lim['max']:+.2f}) min {p0['min_force_N']:.2f} ({p0['min_force_N']-lim['min']:+.2f}) "
      f"uplift {s['max_uplift_at_support_mm']:.3f} ({s['max_uplift_at_support_mm']-lim['up']:+.3f}) mean {p0['mean_force_N']:.2f}  wall {wall:.1f}s")
