"""Benchmark of numerical integration (gn, lm-thesis, scipy's least_squares).

Prints
  (a) gn time per mesh in a batch of 200 consistent meshes (4x4, 8x8, 16x16),
      with 1 and 2 worker processes, and one 64x64 mesh (first call and warm);
  (b) scipy.optimize.least_squares (trf, the same sparse Jacobian, x_scale='jac',
      the same constructive start) on the same meshes, and the time ratio;
  (c) the failure rate (final residual above the true mesh's residual against
      the noisy features) for Gaussian noise of 0.1 %, 1 % and 3 % of each
      feature's standard deviation over the set, on 200 8x8 meshes, with and
      without the multi-start;
  (d) lm-thesis (plain LM from the flat grid): mean per-mesh vertex MSE in the
      canonical frame and after Kabsch alignment, and time per mesh, beside gn;
  (e) gn on stored (float32) 16x16 features, as ``integrate``/``eval`` run it:
      ms per mesh and the vertex error against the true vertices, stopping at
      the features' rounding floor (now) against iterating until an iteration
      gains less than 0.1% (before), and on float64 features.

Run: ``python benchmarks/bench_gn.py`` (``--quick`` for a small run;
``--only e`` for (e) alone; ``--data grids16.h5`` runs (e) on a featurized
dataset's validation split instead of 200 fresh meshes).
"""

from __future__ import annotations

import os

# Many small dense kernels: one BLAS thread per process (see integrate_gn's workers).
for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

from shapemesh.geometry.align import kabsch  # noqa: E402
from shapemesh.geometry.features import compute_features, feature_layout  # noqa: E402
from shapemesh.integrate.gn import integrate_gn, integrate_lm_thesis  # noqa: E402
from shapemesh.integrate.construct import constructive_layout  # noqa: E402
from shapemesh.integrate.residuals import BatchJacobian, angle_weights, residuals  # noqa: E402
from shapemesh.mesh.grid import flat_grid, grid_faces  # noqa: E402


def smooth_meshes(n: int, count: int, seed: int = 0) -> np.ndarray:
    """Random smooth meshes: the project's generator when present, else sin waves."""
    try:
        from shapemesh.data.generate import GenSettings, generate

        return generate(GenSettings(size=n, count=count, seed=seed))[0]
    except ImportError:
        rng = np.random.default_rng(seed)
        V0 = flat_grid(n)
        x, y = V0[:, 0], V0[:, 1]
        V = np.repeat(V0[None], count, 0)
        scale = np.array([0.25, 0.25, 1.0])
        for k in range(3):
            for l in range(3):
                if k + l:
                    a = rng.standard_normal((count, 3)) * 0.35 / (k * k + l * l) * scale
                    ph = rng.uniform(0, 2 * np.pi, (count, 3))
                    V += a[:, None] * np.sin(k * np.pi * x[None, :, None] / 2
                                             + l * np.pi * y[None, :, None] / 2 + ph[:, None])
        return V


def mse(X, V):
    return ((X - V) ** 2).sum(-1).mean(-1)


def rigid_mse(X, V):
    return mse(kabsch(X, V), V)


def timed(f, *a, **k):
    t = time.perf_counter()
    out = f(*a, **k)
    return out, time.perf_counter() - t


def scipy_ls(F, lay, nv, X0, w):
    """scipy least_squares per mesh; returns solutions and total seconds."""
    jac = BatchJacobian(lay, nv)
    out = np.empty_like(X0)
    t = time.perf_counter()
    for i in range(len(F)):
        Fi, wi = F[i:i + 1], w[i:i + 1]
        sol = least_squares(
            lambda x: residuals(x.reshape(1, nv, 3), Fi, lay, wi).ravel(), X0[i].ravel(),
            jac=lambda x: jac(x.reshape(1, nv, 3), wi), method="trf", x_scale="jac",
            tr_solver="lsmr", tr_options=dict(atol=1e-12, btol=1e-12),
            ftol=1e-10, xtol=1e-10, gtol=1e-10, max_nfev=500)
        out[i] = sol.x.reshape(nv, 3)
    return out, time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small counts, no 64x64")
    ap.add_argument("--only", choices=("e",), default=None, help="run only section (e)")
    ap.add_argument("--data", default=None, help="for (e): a featurized 16x16 dataset (its val split)")
    ap.add_argument("--repeat", type=int, default=5, help="for (e): runs per figure (median)")
    args = ap.parse_args()
    q = args.quick
    if args.only == "e":
        stored_features(args.data, args.repeat, q)
        return
    batch = 40 if q else 200
    ls_count = 10 if q else 20
    print(f"# gn benchmark ({'quick' if q else 'full'}); BLAS threads "
          f"{os.environ.get('OPENBLAS_NUM_THREADS')} per process")

    print("\n## (a) gn on consistent features, and (b) scipy least_squares beside it")
    print("| mesh | meshes | gn 1 worker ms/mesh | gn 2 workers ms/mesh | max rigid err | "
          "least_squares ms/mesh | ratio ls/gn(1) | ls max rigid err |")
    print("|---|---|---|---|---|---|---|---|")
    for n in (4, 8, 16):
        nv = (n + 1) ** 2
        lay = feature_layout(grid_faces(n))
        V = smooth_meshes(n, batch, seed=n)
        F = compute_features(V, lay)
        integrate_gn(F[:2], lay, nv)  # warm the caches (schedule, factorisation plan)
        integrate_gn(F[:4], lay, nv, workers=2)  # and start the worker pool
        r1, t1 = timed(integrate_gn, F, lay, nv)
        r2, t2 = timed(integrate_gn, F, lay, nv, workers=2)
        err = np.sqrt(((kabsch(r1.V, V) - V) ** 2).sum(-1).max(-1)).max()
        w = angle_weights(F, lay)
        X0 = constructive_layout(F[:ls_count], lay, nv)
        Xs, ts = scipy_ls(F[:ls_count], lay, nv, X0, w[:ls_count])
        t_gn_sub = timed(integrate_gn, F[:ls_count], lay, nv)[1]
        err_ls = np.sqrt(((kabsch(Xs, V[:ls_count]) - V[:ls_count]) ** 2).sum(-1).max(-1)).max()
        print(f"| {n}x{n} | {batch} | {1e3 * t1 / batch:.2f} | {1e3 * t2 / batch:.2f} | {err:.1e} | "
              f"{1e3 * ts / ls_count:.1f} | {ts / t_gn_sub:.1f} (on {ls_count}) | {err_ls:.1e} |")
    # Same start, inexact features: the solvers proper (gn single start).
    n = 8
    nv = (n + 1) ** 2
    lay = feature_layout(grid_faces(n))
    V = smooth_meshes(n, ls_count, seed=8)
    F = compute_features(V, lay)
    Fn = F + 0.01 * F.std(0) * np.random.default_rng(0).standard_normal(F.shape)
    w = angle_weights(Fn, lay)
    rg, tg = timed(integrate_gn, Fn, lay, nv, multistart=False)
    Xs, ts = scipy_ls(Fn, lay, nv, constructive_layout(Fn, lay, nv), w)
    rs = np.linalg.norm(residuals(Xs, Fn, lay, w), axis=1)
    print(f"| 8x8, 1 % noise, both from the constructive start | {ls_count} | {1e3 * tg / ls_count:.1f} "
          f"(single start) | - | residual ratio ls/gn: median {np.median(rs / rg.residual):.4f}, "
          f"max {np.max(rs / rg.residual):.2f} | {1e3 * ts / ls_count:.1f} | {ts / tg:.1f} | - |")
    if not q:
        n = 64
        nv = (n + 1) ** 2
        lay = feature_layout(grid_faces(n))
        V = smooth_meshes(n, 2, seed=64)
        F = compute_features(V, lay)
        r, t_cold = timed(integrate_gn, F[:1], lay, nv)
        r, t_warm = timed(integrate_gn, F[1:], lay, nv)
        err = np.sqrt(((kabsch(r.V, V[1:]) - V[1:]) ** 2).sum(-1)).max()
        X0 = constructive_layout(F[1:], lay, nv)
        Xs, ts = scipy_ls(F[1:], lay, nv, X0, angle_weights(F[1:], lay))
        err_ls = np.sqrt(((kabsch(Xs, V[1:]) - V[1:]) ** 2).sum(-1)).max()
        print(f"| 64x64 | 1 | first call {1e3 * t_cold:.0f}, warm {1e3 * t_warm:.0f} | - | {err:.1e} | "
              f"{1e3 * ts:.0f} | {ts / t_warm:.1f} | {err_ls:.1e} |")

    print("\n## (c) noisy features, 8x8: failure = residual above the true mesh's residual")
    n, count = 8, (40 if q else 200)
    nv = (n + 1) ** 2
    lay = feature_layout(grid_faces(n))
    V = smooth_meshes(n, count, seed=100)
    F = compute_features(V, lay)
    spread = F.std(0)
    rng = np.random.default_rng(1)
    print("| noise (of std) | multi-start: failures | ms/mesh | single start: failures | ms/mesh |")
    print("|---|---|---|---|---|")
    for level in (0.001, 0.01, 0.03):
        Fn = F + level * spread * rng.standard_normal(F.shape)
        truth = np.linalg.norm(residuals(V, Fn, lay, angle_weights(Fn, lay)), axis=1)
        rm, tm = timed(integrate_gn, Fn, lay, nv, flat=flat_grid(n))
        rs, ts = timed(integrate_gn, Fn, lay, nv, multistart=False)
        fm = int((rm.residual > truth * (1 + 1e-9)).sum())
        fs = int((rs.residual > truth * (1 + 1e-9)).sum())
        print(f"| {100 * level:g} % | {fm}/{count} ({100 * fm / count:.1f} %) | {1e3 * tm / count:.0f} | "
              f"{fs}/{count} ({100 * fs / count:.1f} %) | {1e3 * ts / count:.0f} |")

    print("\n## (d) lm-thesis (LM from the flat grid) beside gn, consistent features")
    print("| mesh | meshes | lm-thesis MSE canonical | lm-thesis MSE after Kabsch | lm-thesis ms/mesh | "
          "outliers (Kabsch MSE > 1e-3) | gn MSE after Kabsch | gn ms/mesh |")
    print("|---|---|---|---|---|---|---|---|")
    count = 10 if q else 50
    for n in (4, 8, 16):
        nv = (n + 1) ** 2
        lay = feature_layout(grid_faces(n))
        V = smooth_meshes(n, count, seed=200 + n)  # in the canonical ('grid') frame
        F = compute_features(V, lay)
        flat = flat_grid(n)
        rl, tl = timed(integrate_lm_thesis, F, lay, flat)
        canon = kabsch(rl.V, flat - flat.mean(0))
        rg, tg = timed(integrate_gn, F, lay, nv, flat=flat)
        m_rig = rigid_mse(rl.V, V)
        print(f"| {n}x{n} | {count} | {mse(canon, V).mean():.6f} | {m_rig.mean():.6f} | "
              f"{1e3 * tl / count:.0f} | {int((m_rig > 1e-3).sum())} | {rigid_mse(rg.V, V).mean():.1e} | "
              f"{1e3 * tg / count:.1f} |")
    print("\nthesis (Figure 6.2, MATLAB LM, 200 meshes): 0.078949 / 0.155008 / 1.001953")
    stored_features(args.data, args.repeat, q)


def stored_features(data, repeat: int, quick: bool):
    """(e): gn on float32 features, stopped at their rounding floor or iterated past it."""
    from shapemesh.integrate.api import integrate

    n = 16
    nv = (n + 1) ** 2
    if data:
        from shapemesh.data.store import open_dataset

        with open_dataset(data) as ds:
            idx = ds.split("val")
            F32, V, lay = ds.features(idx), ds.vertices(idx), ds.layout()
        where = f"{data}, val split"
    else:
        lay = feature_layout(grid_faces(n))
        V = smooth_meshes(n, 40 if quick else 200, seed=300)
        F32 = compute_features(V, lay).astype(np.float32)   # as featurize stores them
        where = "fresh meshes"
    F64 = compute_features(V, lay)
    count = len(F32)
    flat = flat_grid(n)

    def err(X):  # per mesh: the largest vertex distance after rigid alignment
        return np.sqrt(((kabsch(X, V) - V) ** 2).sum(-1).max(-1))

    runs = {
        "float32, stop at the rounding floor (now)": lambda: integrate(F32, lay, nv, size=n),
        "float32, until a step gains < 0.1% (before)": lambda: integrate_gn(
            F32.astype(np.float64), lay, nv, flat=flat, ftol=1e-3, float32_floor=False),
        "float64 (consistent)": lambda: integrate(F64, lay, nv, size=n),
    }
    integrate(F32[:2], lay, nv, size=n)  # plan and schedule once
    times = {k: [] for k in runs}
    out = {}
    for _ in range(repeat):  # interleaved, so that load from others falls on all alike
        for k, f in runs.items():
            t = time.perf_counter()
            out[k] = f()
            times[k].append(time.perf_counter() - t)
    print(f"\n## (e) gn on stored float32 16x16 features ({count} meshes, {where}; median of {repeat} runs, "
          f"load {os.getloadavg()[0]:.1f})")
    print("| features, stop | ms/mesh (median) | min | vertex error median | max |")
    print("|---|---|---|---|---|")
    for k in runs:
        e = err(out[k].V)
        t = 1e3 * np.array(times[k]) / count
        print(f"| {k} | {np.median(t):.2f} | {t.min():.2f} | {np.median(e):.1e} | {e.max():.1e} |")


if __name__ == "__main__":
    main()
