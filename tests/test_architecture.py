"""The package graph reads like the pipeline (docs/architecture.md): checked, so it cannot rot.

Every import between shapemesh's packages, at the top of a file or inside a
function, goes from a higher layer to a lower one; no module imports another
module's private names; the exact solver (integrate/) imports no network; training imports no matplotlib.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "shapemesh"

# docs/architecture.md's layers, lowest first: a package may import only from the layers below its own.
LAYERS = [
    {"shapemesh", "errors"},            # the package itself (its version) and the error types
    {"fileio"},                         # atomic writes, file checks
    {"mesh"},                           # grid numbering, topology and recognition, OBJ
    {"geometry"},                       # Laplacian, features, alignment
    {"integrate"},                      # features -> vertices, exactly: gn, lm-thesis
    {"data", "render"},                 # datasets (generate, HDF5 store, featurize); figures
    {"nn"},                             # networks, the training loop, model files
    {"integration"},                    # features -> vertices by any of the four methods (net, net+gn over nn)
    {"evaluation"},                     # the methods' scores on a dataset
    {"user_mesh"},                      # a user's mesh at the boundary: numbering, frame, scale
    {"shape_space", "interp"},          # the learned space: reconstruct, explore; interpolation
    {"constrain"},                      # constraints: projection, latent search, distortion
    {"store", "report"},                # the model store; the results page
    {"app"},                            # one function per command
    {"serve"},                          # the live session: HTTP service, sessions, the page
    {"cli"},                            # parsing and printing
    {"__main__"},                       # python -m shapemesh (and torchrun -m shapemesh)
]
LEVEL = {pkg: k for k, layer in enumerate(LAYERS) for pkg in layer}


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "shapemesh"


def _imports():
    """(importing module, imported module, names) for every import of shapemesh code in shapemesh/."""
    for path in ROOT.rglob("*.py"):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "shapemesh":
                yield module, node.module, [a.name for a in node.names]
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.split(".")[0] == "shapemesh":
                        yield module, a.name, []


def test_every_package_is_in_a_layer():
    packages = {_package(m) for m, _, _ in _imports()} | {p.stem if p.is_file() else p.name
                                                        for p in ROOT.iterdir() if p.suffix == ".py" or
                                                        (p.is_dir() and (p / "__init__.py").exists())}
    packages = {"shapemesh" if p == "__init__" else p for p in packages}
    assert packages <= set(LEVEL), f"not in a layer of docs/architecture.md: {sorted(packages - set(LEVEL))}"


def test_imports_go_down_the_layers():
    upward = [(a, b) for a, b, _ in _imports()
              if _package(a) != _package(b) and LEVEL[_package(b)] >= LEVEL[_package(a)]]
    assert not upward, f"imports against the layers: {upward}"


def test_integrate_needs_only_geometry_and_mesh():
    """The exact solver below the networks: integrate/ imports nothing from nn (nor data, nor anything above)."""
    allowed = {"shapemesh", "errors", "fileio", "mesh", "geometry", "integrate"}
    found = {(a, b) for a, b, _ in _imports() if _package(a) == "integrate"}
    assert found and not [(a, b) for a, b in found if _package(b) not in allowed]
    assert not [(a, b) for a, b in found if _package(b) == "nn"]


# The CLI parses and prints: it reaches the library only through the application layer (and starts serve, which
# sits between the two). errors and fileio lie beneath every layer (every layer raises the errors; the CLI's
# command wrapper watches the outputs being written), and the package root gives the version.
CLI_MAY_IMPORT = {"cli", "serve", "app", "errors", "fileio", "shapemesh"}


def test_cli_imports_only_the_app():
    below = sorted({(a, b) for a, b, _ in _imports() if _package(a) == "cli" and _package(b) not in CLI_MAY_IMPORT})
    assert not below, f"the CLI imports the library past the app: {below}"


def test_no_private_names_across_modules():
    private = [(a, b, n) for a, b, names in _imports() for n in names
               if n.startswith("_") and not n.startswith("__") and a != b]
    assert not private, f"private names imported across modules: {private}"


@pytest.mark.slow  # a training in a fresh process (about 6 s)
def test_training_imports_no_matplotlib(tiny_dataset, tmp_path):
    code = ("import sys; from shapemesh.nn.integrator import train_integrator; "
            f"train_integrator({str(tiny_dataset)!r}, {str(tmp_path / 'm.pt')!r}, epochs=1, batch_size=20, "
            "device='cpu', progress=False); "
            "assert (tmp := __import__('pathlib').Path(" + repr(str(tmp_path / "m.pt")) + ")).exists(); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
    assert not (tmp_path / "m.losses.png").exists()  # the library draws no picture; the command does
