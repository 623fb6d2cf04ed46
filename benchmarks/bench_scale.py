"""Scale and start-up of Gauss-Newton integration (issue 18, items 2, 5 and 6).

Prints
  (a) gn cost against grid size (8, 16, 32, 64, 128): the first call in a
      fresh process (solver planning and the layout schedule included) and
      warm calls, ms per mesh, consistent float64 features, one mesh per call;
      writes the log-log plot ``docs/img/gn_cost_vs_size.png``;
  (b) start-up: wall time of ``shapemesh integrate one.obj --method gn -o
      out.obj`` on a 16x16 mesh, process start included, and the import time
      of ``shapemesh.cli`` and of ``shapemesh.integrate.gn``;
  (c) ``shapemesh integrate data.h5 --workers 1`` against ``--workers 2`` on
      400 16x16 meshes (stored float32 features): wall time, and CPU time of
      the process tree (user + system), whose ratio says how much work the
      second process adds whatever else holds the cores.

Timings are medians over ``--repeat`` runs (the development machine's 2 cores
are shared with other jobs; the load average is printed beside).

Run: ``python benchmarks/bench_scale.py`` (``--quick``: sizes up to 64,
fewer repeats; ``--no-plot``).
"""

from __future__ import annotations

import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

SM = str(Path(sys.executable).with_name("shapemesh"))
ROOT = Path(__file__).resolve().parents[1]

# One grid size in a fresh process: the first call pays planning, later ones do not.
_ONE_SIZE = r"""
import json, sys, time
t0 = time.perf_counter()
from shapemesh.data.generate import GenSettings, generate
from shapemesh.geometry.align import kabsch
from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.integrate.gn import integrate_gn
from shapemesh.mesh.grid import grid_faces
n, warm = int(sys.argv[1]), int(sys.argv[2])
V = generate(GenSettings(size=n, count=warm + 1, seed=n))[0]
lay = feature_layout(grid_faces(n))
F = compute_features(V, lay)
nv = (n + 1) ** 2
times, its, errs = [], [], []
for k in range(warm + 1):
    t = time.perf_counter()
    r = integrate_gn(F[k:k + 1], lay, nv)
    times.append(time.perf_counter() - t)
    its.append(int(r.iterations[0]))
    errs.append(float(np.sqrt(((kabsch(r.V, V[k:k + 1]) - V[k:k + 1]) ** 2).sum(-1)).max()))
print(json.dumps(dict(first=times[0], warm=times[1:], iterations=its, err=max(errs))))
""".replace("import json, sys, time", "import json, sys, time\nimport numpy as np")


def load() -> str:
    return "load %.1f" % os.getloadavg()[0]


def children_cpu() -> float:
    u = resource.getrusage(resource.RUSAGE_CHILDREN)
    return u.ru_utime + u.ru_stime


def run(args, **kw) -> tuple[float, float]:
    """Run a command; its wall time and the CPU time of its process tree."""
    c0, t0 = children_cpu(), time.perf_counter()
    subprocess.run([str(a) for a in args], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kw)
    return time.perf_counter() - t0, children_cpu() - c0


def cost_vs_size(sizes, repeat: int, plot: bool):
    print("\n## (a) gn cost vs grid size (one mesh a call, consistent float64 features)")
    print("| grid | vertices | features | first call ms | warm ms (median) | iterations | max vertex error |")
    print("|---|---|---|---|---|---|---|")
    rows = []
    for n in sizes:
        warm = 3 if n <= 64 else 1  # 128x128: minutes a run
        firsts, warms = [], []
        for _ in range(repeat if n <= 64 else 1):
            out = subprocess.run([sys.executable, "-c", _ONE_SIZE, str(n), str(warm)], check=True,
                                 capture_output=True, text=True).stdout
            d = json.loads(out.strip().splitlines()[-1])
            firsts.append(d["first"])
            warms += d["warm"]
        from shapemesh.geometry.features import feature_layout
        from shapemesh.mesh.grid import grid_faces

        dim = feature_layout(grid_faces(n)).dim
        f, w = 1e3 * np.median(firsts), 1e3 * np.median(warms)
        rows.append((n, f, w))
        print(f"| {n}x{n} | {(n + 1) ** 2} | {dim} | {f:.0f} | {w:.0f} | {d['iterations']} | {d['err']:.1e} |",
              flush=True)
    print(f"({load()})")
    if plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        ns = np.array([r[0] for r in rows], float)
        nv = (ns + 1) ** 2
        fig, ax = plt.subplots(figsize=(5.5, 4))
        ax.loglog(nv, [r[1] for r in rows], "o-", label="first call in a process")
        ax.loglog(nv, [r[2] for r in rows], "s-", label="warm call")
        ref = np.array([r[2] for r in rows])[-1] * (nv / nv[-1]) ** 1.5
        ax.loglog(nv, ref, "k:", lw=1, label=r"$\propto n_v^{1.5}$")
        for n, x, y in zip(ns, nv, [r[2] for r in rows]):
            ax.annotate(f"{int(n)}x{int(n)}", (x, y), textcoords="offset points", xytext=(4, -12), fontsize=8)
        ax.set_xlabel("vertices")
        ax.set_ylabel("ms per mesh")
        ax.set_title("gn, one mesh a call (2 shared cores)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        out = ROOT / "docs" / "img" / "gn_cost_vs_size.png"
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.tight_layout()
        fig.savefig(out, dpi=110)
        print(f"wrote {out.relative_to(ROOT)}")


def startup(tmp: Path, repeat: int):
    print("\n## (b) start-up: `shapemesh integrate one.obj --method gn -o out.obj`, 16x16")
    data = tmp / "one.h5"
    run([SM, "gen", "--size", "16", "-n", "1", "-o", data])
    obj = tmp / "one.obj"
    from shapemesh.data.store import open_dataset
    from shapemesh.mesh.obj import write_obj

    with open_dataset(data, check_features=False) as ds:
        write_obj(obj, ds.vertices([0])[0], ds.faces)
    walls = [run([SM, "integrate", obj, "--method", "gn", "-o", tmp / "out.obj"])[0] for _ in range(repeat)]
    bare = [run([sys.executable, "-c", "pass"])[0] for _ in range(repeat)]
    imp = {}
    for mod in ("shapemesh.cli", "shapemesh.integrate.gn"):
        code = f"import time; t = time.perf_counter(); import {mod}; print(time.perf_counter() - t)"
        imp[mod] = np.median([float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                                   check=True).stdout) for _ in range(repeat)])
    print(f"wall: median {np.median(walls):.2f} s (min {min(walls):.2f}, max {max(walls):.2f}, {repeat} runs); "
          f"bare python start {np.median(bare):.2f} s; import shapemesh.cli {imp['shapemesh.cli']:.2f} s, "
          f"shapemesh.integrate.gn {imp['shapemesh.integrate.gn']:.2f} s ({load()})")


def workers(tmp: Path, count: int, repeat: int):
    print(f"\n## (c) `shapemesh integrate data.h5 --method gn --workers 1|2`, {count} 16x16 meshes (float32)")
    data = tmp / "many.h5"
    run([SM, "gen", "--size", "16", "-n", count, "-o", data])
    run([SM, "featurize", data])
    res = {1: [], 2: []}
    for _ in range(repeat):
        for w in (1, 2):
            res[w].append(run([SM, "integrate", data, "--method", "gn", "--workers", w, "-o", tmp / f"w{w}.h5"]))
    (w1, c1), (w2, c2) = (np.median(np.array(res[w]), 0) for w in (1, 2))
    print("| workers | wall s (median) | CPU s, process tree | wall speed-up | CPU ratio |")
    print("|---|---|---|---|---|")
    print(f"| 1 | {w1:.2f} | {c1:.2f} | 1 | 1 |")
    print(f"| 2 | {w2:.2f} | {c2:.2f} | {w1 / w2:.2f} | {c2 / c1:.2f} |")
    print(f"(cores: {os.cpu_count()}, {load()}; the walls include process start and the pool's start-up)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="sizes up to 64, fewer repeats")
    ap.add_argument("--repeat", type=int, default=None, help="runs per figure (default 5; --quick 2)")
    ap.add_argument("--no-plot", action="store_true", help="do not write docs/img/gn_cost_vs_size.png")
    ap.add_argument("--only", choices=("size", "startup", "workers"), default=None)
    a = ap.parse_args()
    repeat = a.repeat or (2 if a.quick else 5)
    sizes = (8, 16, 32, 64) if a.quick else (8, 16, 32, 64, 128)
    print(f"# gn scale and start-up; cores {os.cpu_count()}, {load()}")
    with tempfile.TemporaryDirectory(prefix="shapemesh-bench-scale-") as tmp:
        tmp = Path(tmp)
        if a.only in (None, "size"):
            cost_vs_size(sizes, repeat, plot=not a.no_plot and not a.quick)
        if a.only in (None, "startup"):
            startup(tmp, repeat)
        if a.only in (None, "workers"):
            workers(tmp, 100 if a.quick else 400, repeat if not a.quick else 1)


if __name__ == "__main__":
    main()
