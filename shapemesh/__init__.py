"""shapemesh: learned, constrained shape spaces for architectural quad meshes.

The pipeline, one subpackage a stage:

* :mod:`shapemesh.mesh`: OBJ files, grid numbering, topology;
* :mod:`shapemesh.geometry`: the polygon Laplacian, features, alignment;
* :mod:`shapemesh.data`: dataset generation and the HDF5 store;
* :mod:`shapemesh.integrate`: features back to vertices, exactly (gn, lm-thesis);
* :mod:`shapemesh.nn`: the integration network, the autoencoder, training;
* :mod:`shapemesh.integration`: by any method, the networks' (net, net+gn) too;
* :mod:`shapemesh.cli`: the ``shapemesh`` command.

Importing it changes nothing in the importing process (no environment
variable, no thread count): the ``shapemesh`` command sets its BLAS threads at
its entry (:func:`shapemesh.cli.common.one_blas_thread`).
"""

__version__ = "0.1.0"
