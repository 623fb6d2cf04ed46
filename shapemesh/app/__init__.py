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
:mod:`.dataset`         generate, featurize, render (GenOptions, FeaturizeOptions, RenderOptions)
:mod:`.info`            describe (InfoOptions)
:mod:`.integrate`       integrate_meshes, evaluate_methods (IntegrateOptions, EvalOptions)
:mod:`.shape`           interpolate_files, constrain_file, reconstruct_file, explore_file
:mod:`.train`           fit_integrator, fit_autoencoder (TrainIntegratorOptions, TrainAutoencoderOptions)
:mod:`.models`          list_models, build_model, model_path (ListOptions, BuildOptions)
:mod:`.report`          make_report (ReportOptions)
======================  ==========================================

A command's function takes its options dataclass (:mod:`.types`) and returns a result whose
``summary()`` is what the CLI prints: each option is a field of one dataclass, and no function repeats the
fields as keywords (train_integrator_file and train_autoencoder_file, which the two train functions call,
pass the training's own settings on to :class:`~shapemesh.nn.train.FitConfig`).

The boundary type every command reads a user's mesh into, :class:`~shapemesh.user_mesh.UserMesh`
(numbering, frame, scale), lives one layer down, in :mod:`shapemesh.user_mesh`, because the
library's functions over a user's mesh (interp, shape_space, constrain) take it too.

The submodules are not imported here: each pulls in only what its command
needs (h5py, torch, matplotlib cost start-up time).
"""
