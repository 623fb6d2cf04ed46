"""Commands that make new shapes: interp (and constrain)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from shapemesh.cli import app
from shapemesh.cli.common import command, say
from shapemesh.errors import ShapemeshError


def load_any_model(path: Path | None, device: str):
    """An integrator or an autoencoder model file, or None."""
    if path is None:
        return None
    from shapemesh.nn.checkpoint import load_model
    from shapemesh.nn.device import resolve_device

    return load_model(path, resolve_device(device))


@command(app)
def interp(
    a: Path = typer.Argument(..., help="First mesh (.obj, an n x n grid in any numbering and frame)."),
    b: Path = typer.Argument(..., help="Last mesh (.obj, the same grid size)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder for step_000.obj, step_001.obj, ..."),
    model: Path = typer.Option(None, "--model", help="Integration network or autoencoder (.pt)."),
    steps: int = typer.Option(8, "--steps", help="Meshes from A to B inclusive (at least 2)."),
    space: str = typer.Option("features", "--space", help="features (lengths and angles) or latent (autoencoder)."),
    method: str = typer.Option("net+gn", "--method", help="Integration of each step: net, net+gn or gn."),
    png: bool = typer.Option(False, "--png", help="Also write OUT/strip.png: ours above a vertex-space blend."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda."),
):
    """Interpolate from A to B in feature space (or latent space); steps come back in A's frame and numbering."""
    from shapemesh.data.featurize import load_quad_mesh
    from shapemesh.interp import interpolate, length_deviation
    from shapemesh.mesh.obj import write_obj

    if steps < 2:
        raise ShapemeshError(f"--steps must be at least 2 (A and B themselves), got {steps}")
    if out.exists() and not out.is_dir():
        raise ShapemeshError(f"-o {out} exists and is not a folder")
    ma, FA = load_quad_mesh(a)
    mb, FB = load_quad_mesh(b)
    net = load_any_model(model, device)
    r = interpolate(ma.V, FA, mb.V, FB, steps=steps, space=space, method=method, model=net, workers=1)
    out.mkdir(parents=True, exist_ok=True)
    for k, V in enumerate(r.V):
        write_obj(out / f"step_{k:03d}.obj", V, FA, header=f"shapemesh interp t={r.t[k]:.6g} ({space}, {method})")
    dev = length_deviation(r.V, FA, r.t)
    if png:
        from shapemesh.render import render_strip

        render_strip(None, FA, out / "strip.png", rows=[r.V, r.V_vertex],
                     row_labels=[f"{space} ({method})", "vertex blend (thesis)"],
                     titles=[f"t = {x:.2f}" for x in r.t])
    say(f"wrote {steps} steps to {out}/ in {r.seconds:.2f} s ({1e3 * r.seconds / steps:.1f} ms per step); "
        f"max length deviation from the straight line {dev.max():.2e} of the mean length"
        + (f"; {out / 'strip.png'}" if png else ""))
