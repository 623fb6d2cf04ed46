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
