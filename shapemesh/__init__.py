"""shapemesh: learned, constrained shape spaces for architectural quad meshes.

The pipeline, one subpackage a stage:

* :mod:`shapemesh.mesh`: OBJ files, grid numbering, topology;
* :mod:`shapemesh.geometry`: the polygon Laplacian, features, alignment;
* :mod:`shapemesh.data`: dataset generation and the HDF5 store;
* :mod:`shapemesh.integrate`: features back to vertices;
* :mod:`shapemesh.nn`: the integration network, the autoencoder, training;
* :mod:`shapemesh.cli`: the ``shapemesh`` command.
"""

__version__ = "0.1.0"

import os as _os

# numpy's BLAS on one thread unless the user says otherwise. Our BLAS calls are
# small (batched 3x3 SVDs, banded solves of a few hundred unknowns), where
# threads cost more than they give; on a busy machine a threaded banded
# Cholesky of 16x16 constraint projection took 40 times longer. It must be set
# before numpy loads, so it lives here; torch's threads are not affected.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _one_blas_thread_if_numpy_came_first() -> None:
    """The environment variable only counts before numpy loads; a program that imported numpy first (most
    do) gets OpenBLAS's own default, and on busy cores the solvers then ran several times slower (64x64 gn:
    3.5 s against 0.7 s). So ask the OpenBLAS that numpy bundles, by name, when the user set nothing."""
    import sys

    if "numpy" not in sys.modules or _os.environ.get("OPENBLAS_NUM_THREADS") != "1" \
            or "OMP_NUM_THREADS" in _os.environ and _os.environ["OMP_NUM_THREADS"] != "1":
        return
    try:
        import ctypes
        import glob

        libs = _os.path.join(_os.path.dirname(sys.modules["numpy"].__file__), "..", "numpy.libs")
        for path in glob.glob(_os.path.join(libs, "*openblas*")):
            lib = ctypes.CDLL(path)
            for name in ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                         "openblas_set_num_threads64_", "openblas_set_num_threads"):
                fn = getattr(lib, name, None)
                if fn is not None:
                    fn(1)
                    return
    except OSError:  # not numpy's OpenBLAS wheel (a system BLAS, MKL): leave it as it is
        return


_one_blas_thread_if_numpy_came_first()
