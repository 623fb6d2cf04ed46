"""The application layer: one plain function per command.

Each function takes plain Python values (paths, numbers, a progress
callback), does what the command does (reads the inputs, calls the library,
writes the outputs) and returns a result object the caller prints. The CLI
(:mod:`shapemesh.cli`) parses options, calls one of these and prints; the
library computes. Bad argument values raise
:class:`~shapemesh.errors.ParameterError` naming the parameter; the CLI says
the flag.

======================  ==========================================
module                  functions
======================  ==========================================
:mod:`.dataset`         generate_file, featurize_file, render_file
:mod:`.info`            info
:mod:`.integrate`       integrate_file, evaluate_file
:mod:`.shape`           interpolate_files, constrain_file, reconstruct_file, explore_file
:mod:`.train`           train_integrator_file, train_autoencoder_file
======================  ==========================================

The boundary type every command reads a user's mesh into, :class:`~shapemesh.user_mesh.UserMesh`
(numbering, frame, scale), lives one layer down, in :mod:`shapemesh.user_mesh`, because the
library's functions over a user's mesh (interp, shape_space, constrain) take it too.

The submodules are not imported here: each pulls in only what its command
needs (h5py, torch, matplotlib cost start-up time).
"""
