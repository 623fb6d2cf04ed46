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
