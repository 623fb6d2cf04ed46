"""Bad input to train integrator and train autoencoder (and the model store's models list).

Each case must give one line on stderr, a non-zero exit, no traceback and
no file written. It runs one command line through typer's CliRunner on the folder of
broken files of :func:`tests.conftest.bad`; :func:`tests.conftest.check_bad_input`
says what each checks. docs/bad-input.md lists every case with the message it gives.
"""

from __future__ import annotations

import pytest

from tests.conftest import C, check_bad_input

# {b}: the folder of broken files; {d}: the tiny 4x4 dataset; {i}, {a}: its integrator and autoencoder;
# {o}: an empty output folder.
CASES = [
    # train integrator
    C("train integrator", "missing dataset", "train integrator {b}/missing.h5 -o {o}/m.pt", "dataset file not found"),
    C("train integrator", "not HDF5", "train integrator {b}/text.h5 -o {o}/m.pt", "is not an HDF5 file"),
    C("train integrator", "older schema version", "train integrator {b}/old.h5 -o {o}/m.pt", "has schema version 0"),
    C("train integrator", "truncated HDF5", "train integrator {b}/truncated.h5 -o {o}/m.pt", "truncated or damaged"),
    C("train integrator", "no features yet", "train integrator {b}/raw.h5 -o {o}/m.pt", "has no features yet"),
    C("train integrator", "infinite vertex", "train integrator {b}/nan_vertices.h5 -o {o}/m.pt",
      "features or vertices contain NaN or infinite values"),
    C("train integrator", "no training meshes", "train integrator {b}/no_train.h5 -o {o}/m.pt", "has no training meshes"),
    C("train integrator", "no validation split", "train integrator {b}/no_val.h5 -o {o}/m.pt", "has no split 'val'"),
    C("train integrator", "split out of range", "train integrator {b}/bad_split.h5 -o {o}/m.pt",
      "split/val must list mesh indices in 0..59"),
    C("train integrator", "--epochs 0", "train integrator {d} --epochs 0 -o {o}/m.pt", "--epochs must be at least 1"),
    C("train integrator", "--batch-size 0", "train integrator {d} --batch-size 0 -o {o}/m.pt",
      "--batch-size must be at least 1 (got 0)"),
    C("train integrator", "--lr 0", "train integrator {d} --lr 0 -o {o}/m.pt", "--lr must be a positive number (got 0.0)"),
    C("train integrator", "--lr nan", "train integrator {d} --lr nan -o {o}/m.pt", "--lr must be a positive number"),
    C("train integrator", "diverging --lr", "train integrator {d} --lr 1e30 --epochs 2 --batch-size 20 -o {o}/m.pt",
      "training diverged at epoch 1"),
    C("train integrator", "output not .pt", "train integrator {d} -o {o}/m.h5", "must end in .pt"),
    C("train integrator", "output folder missing", "train integrator {d} -o {o}/no/m.pt", "does not exist"),
    C("train integrator", "an OBJ as data", "train integrator {b}/g4.obj -o {o}/m.pt", "is not an HDF5 file"),

    # train autoencoder
    C("train autoencoder", "--integrator missing", "train autoencoder {d} --integrator {b}/missing.pt -o {o}/a.pt",
      "model file not found"),
    C("train autoencoder", "--integrator carrying code", "train autoencoder {d} --integrator {b}/code.pt -o {o}/a.pt",
      "is refused"),
    C("train autoencoder", "--integrator not a torch file", "train autoencoder {d} --integrator {b}/text.pt -o {o}/a.pt",
      "is not a model file"),
    C("train autoencoder", "--integrator an autoencoder", "train autoencoder {d} --integrator {a} -o {o}/a.pt",
      "is an autoencoder model; this needs an integrator model"),
    C("train autoencoder", "--integrator a checkpoint", "train autoencoder {d} --integrator {b}/checkpoint.pt "
      "-o {o}/a.pt", "it looks like a training checkpoint"),
    C("train autoencoder", "grid size not the integrator's", "train autoencoder {b}/size3.h5 --integrator {i} "
      "-o {o}/a.pt", "model was trained on 4x4 grids (230 features)"),
    C("train autoencoder", "NaN feature", "train autoencoder {b}/nan_features.h5 --integrator {i} -o {o}/a.pt",
      "features or vertices contain NaN or infinite values"),
    C("train autoencoder", "no training meshes", "train autoencoder {b}/no_train.h5 --integrator {i} -o {o}/a.pt",
      "has no training meshes"),
    C("train autoencoder", "--latent 0", "train autoencoder {d} --integrator {i} --latent 0 -o {o}/a.pt",
      "--latent, --hidden and --layers must be at least 1"),
    C("train autoencoder", "--epochs 0", "train autoencoder {d} --integrator {i} --epochs 0 -o {o}/a.pt",
      "--epochs must be at least 1"),
    C("train autoencoder", "--lr nan", "train autoencoder {d} --integrator {i} --lr nan -o {o}/a.pt",
      "--lr must be a positive number"),
    C("train autoencoder", "output is the integrator", "train autoencoder {d} --integrator {i} -o {i}",
      "is also an input"),

    # issue 15: outputs that are inputs, or files the command did not make
    C("train integrator", "-o a folder", "train integrator {d} -o {b}/dir.pt", "cannot write {b}/dir.pt: it is a folder"),
    C("train integrator", "-o an autoencoder", "train integrator {d} -o {b}/ae_mixed.pt",
      "output {b}/ae_mixed.pt exists and is an autoencoder model, not an integrator model: refusing to replace it"),
    C("train autoencoder", "-o someone else's torch file", "train autoencoder {d} --integrator {i} -o {b}/foreign.pt",
      "output {b}/foreign.pt exists and is a torch file that is no shapemesh model, not an autoencoder model"),
    C("train integrator", "OUT.losses.csv a folder", "train integrator {d} -o {b}/csv_folder.pt",
      "cannot write {b}/csv_folder.losses.csv: it is a folder"),

    # issue 15: damaged checkpoints on --resume, and a bare rerun beside one
    C("train integrator", "rerun beside a checkpoint", "train integrator {d} -o {b}/ck_good.pt",
      "{b}/ck_good.ckpt holds an earlier run's checkpoint (epoch 3 of 3): run with --resume to continue it, "
      "or --restart to start over"),
    C("train autoencoder", "rerun beside a checkpoint", "train autoencoder {d} --integrator {i} -o {b}/ck_ae.pt",
      "{b}/ck_ae.ckpt holds an earlier run's checkpoint (epoch 3 of 3): run with --resume"),
    C("train integrator", "rerun beside a damaged checkpoint", "train integrator {d} -o {b}/ck_text.pt",
      "ck_text.ckpt holds a file that is no valid checkpoint: run with --resume"),
    C("train integrator", "--resume and --restart", "train integrator {d} -o {o}/m.pt --resume --restart",
      "--resume continues OUT.ckpt and --restart replaces it: give one of them"),
    C("train integrator", "--resume: checkpoint not a torch file", "train integrator {d} -o {b}/ck_text.pt --resume",
      "ck_text.ckpt is not a training checkpoint (not a torch file, or damaged)"),
    C("train integrator", "--resume: truncated checkpoint", "train integrator {d} -o {b}/ck_truncated.pt --resume",
      "ck_truncated.ckpt is not a training checkpoint (not a torch file, or damaged)"),
    C("train integrator", "--resume: a model file as checkpoint", "train integrator {d} -o {b}/ck_model.pt --resume",
      "ck_model.ckpt is not a shapemesh training checkpoint (it is a model file)"),
    C("train integrator", "--resume: checkpoint missing a part", "train integrator {d} -o {b}/ck_missing.pt --resume",
      "ck_missing.ckpt is a damaged training checkpoint (missing optimizer): remove it, or train with --restart"),
    C("train integrator", "--resume: negative epoch", "train integrator {d} -o {b}/ck_negative.pt --resume",
      "ck_negative.ckpt is a damaged training checkpoint (its epoch -1 is not a count of epochs)"),
    C("train integrator", "--resume: epoch not a number", "train integrator {d} -o {b}/ck_string_epoch.pt --resume",
      "its epoch '3' is not a count of epochs"),
    C("train integrator", "--resume: NaN weights", "train integrator {d} -o {b}/ck_nan.pt --resume",
      "its weights hold NaN or infinite values"),
    C("train integrator", "--resume: random state damaged", "train integrator {d} -o {b}/ck_rng.pt --resume",
      "its random-number state 'torch' is not a generator's"),
    C("train integrator", "--resume: history too short", "train integrator {d} -o {b}/ck_history.pt --resume",
      "its history does not list 3 epochs"),
    C("train integrator", "--resume: weights a list", "train integrator {d} -o {b}/ck_list_model.pt --resume",
      "its model is a list, not a dict"),
    C("train integrator", "--resume: weights of other shapes", "train integrator {d} -o {b}/ck_shapes.pt --resume --recipe thesis "
      "--epochs 3 --batch-size 20 --device cpu", "ck_shapes.ckpt is a damaged training checkpoint (Error(s) in "
      "loading state_dict"),
    C("train integrator", "--resume: optimizer moments of other shapes", "train integrator {d} -o {b}/ck_moments.pt "
      "--resume --recipe thesis --epochs 3 --batch-size 20 --device cpu", "ck_moments.ckpt is a damaged training checkpoint "
      "(optimizer state exp_avg is"),

    # issue 15: far coordinates, data outside the file
    C("train integrator", "HDF5 virtual dataset", "train integrator {b}/virtual.h5 -o {o}/m.pt", "is refused"),

    # issue 15: features that are not their vertices'
    C("train integrator", "features of other meshes", "train integrator {b}/shuffled.h5 -o {o}/m.pt",
      "shuffled.h5: the stored features are not those of the vertices (mesh 0, feature 0"),
    C("train autoencoder", "angles in degrees", "train autoencoder {b}/degrees.h5 --integrator {i} -o {o}/a.pt",
      "degrees.h5: the stored features are not those of the vertices (mesh 0, feature 150"),

    # issue 30: --json takes a path in every command
    C("models list", "--json not .json", "models list --json {o}/m.txt", "must end in .json"),
    # issue 28: side files are never the user's own
    C("train integrator", "the user's OUT.losses.csv beside -o", "train integrator {d} -o {b}/side/m.pt",
      "{b}/side/m.losses.csv exists and was not written by 'shapemesh train': refusing to replace a file you did "
      "not name (choose another -o, or remove it)"),
]


@pytest.mark.parametrize("args, message, code", CASES)
def test_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code):
    check_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code)
