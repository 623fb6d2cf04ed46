"""The package graph reads like the pipeline (docs/architecture.md): checked, so it cannot rot.

Every import between shapemesh's packages, at the top of a file or inside a
function, goes from a higher layer to a lower one; no module imports another
module's private names; the exact solver (integrate/) imports no network; training imports no matplotlib.
"""

from __future__ import annotations

import ast
import re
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


def _test_imports(test: Path) -> set[str]:
    """Every shapemesh module a test file imports: ``from a.b import c`` gives a.b and a.b.c (c may be a module)."""
    found = set()
    for node in ast.walk(ast.parse(test.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "shapemesh":
            found |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "shapemesh"}
    return found


def test_every_module_has_tests_as_architecture_md_says():
    """docs/architecture.md's "Tests" table names, for every module, test modules that reach it (checked here)."""
    doc = (ROOT.parent / "docs" / "architecture.md").read_text()
    rows = {}
    for line in doc.split("## Tests", 1)[1].splitlines():
        m = re.match(r"\| `(shapemesh/[\w/]+\.py)` \| (.+) \|$", line)
        if m:
            rows[m.group(1)] = m.group(2)
    modules = {str(p.relative_to(ROOT.parent)) for p in ROOT.rglob("*.py")
               if p.name != "__init__.py" or p.parent == ROOT}
    assert modules <= set(rows), f"modules without a row in architecture.md's Tests table: {sorted(modules - set(rows))}"
    assert set(rows) <= modules, f"rows for modules that no longer exist: {sorted(set(rows) - modules)}"
    tests = ROOT.parent / "tests"
    unreached = []
    for path, text in rows.items():
        names = re.findall(r"\btest_\w+", text)
        missing = [t for t in names if not (tests / f"{t}.py").is_file()]
        assert names and not missing, f"{path}: no such test module {missing or text!r}"
        parts = Path(path).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        through = text.split("through", 1)[1] if "through" in text else ""
        via = {module} | set(re.findall(r"shapemesh(?:\.\w+)+", through))
        if not any(via & _test_imports(tests / f"{t}.py") for t in names):
            unreached.append((path, sorted(via)))
    assert not unreached, f"rows whose test modules import neither the module nor what it goes through: {unreached}"
