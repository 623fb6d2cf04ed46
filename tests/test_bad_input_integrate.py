"""Bad input to integrate and eval.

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
    # integrate
    C("integrate", "unknown --method", "integrate {d} --method magic -o {o}/x.h5", "unknown --method 'magic'"),
    C("integrate", "net without --model", "integrate {d} --method net -o {o}/x.h5",
      "no 4x4 model in the model store"),
    C("integrate", "--model missing", "integrate {d} --method net --model {b}/missing.pt -o {o}/x.h5",
      "model file not found"),
    C("integrate", "unused --model missing", "integrate {b}/g4.obj --model {b}/missing.pt -o {o}/x.obj",
      "model file not found"),
    C("integrate", "--model carrying code", "integrate {d} --method net --model {b}/code.pt -o {o}/x.h5",
      "is refused: it holds pickled code"),
    C("integrate", "--model a dataset", "integrate {d} --method net --model {d} -o {o}/x.h5", "is not a model file"),
    C("integrate", "--model an autoencoder", "integrate {d} --method net --model {a} -o {o}/x.h5",
      "is an autoencoder model; this needs an integrator model"),
    C("integrate", "OBJ grid size not the model's", "integrate {b}/g5.obj --method net --model {i} -o {o}/x.obj",
      "model was trained on 4x4 grids (230 features); this data has 5x5 grids (368 features)"),
    C("integrate", "dataset grid size not the model's", "integrate {b}/size3.h5 --method net+gn --model {i} -o {o}/x.h5",
      "model was trained on 4x4 grids (230 features); this data has 3x3 grids (124 features)"),
    C("integrate", "grid of another size with net", "integrate {b}/strip.obj --method net --model {i} -o {o}/x.obj",
      "model was trained on 4x4 grids (230 features); this data has 1x2 grids (21 features)"),
    C("integrate", "non-grid mesh with net", "integrate {b}/ell.obj --method net --model {i} -o {o}/x.obj",
      "model was trained on 4x4 grids (230 features); this data has 34 features"),
    C("integrate", "non-grid mesh with lm-thesis", "integrate {b}/ell.obj --method lm-thesis -o {o}/x.obj",
      "--method lm-thesis starts from the flat grid, so it needs a grid mesh"),
    C("integrate", "triangles", "integrate {b}/tri.obj -o {o}/x.obj", "face 1 is a triangle"),
    C("integrate", "non-manifold", "integrate {b}/nonmanifold.obj -o {o}/x.obj", "not manifold"),
    C("integrate", "collapsed mesh", "integrate {b}/collapsed.obj -o {o}/x.obj", "the mesh is degenerate"),
    C("integrate", "NaN coordinate", "integrate {b}/nan.obj -o {o}/x.obj", "nan.obj:2: vertex coordinate is NaN"),
    C("integrate", "NaN feature", "integrate {b}/nan_features.h5 -o {o}/x.h5",
      "features contain NaN or infinite values (mesh 2, feature 3)"),
    C("integrate", "no features yet", "integrate {b}/raw.h5 -o {o}/x.h5", "has no features yet: run 'shapemesh featurize"),
    C("integrate", "not HDF5", "integrate {b}/text.h5 -o {o}/x.h5", "is not an HDF5 file"),
    C("integrate", "older schema version", "integrate {b}/old.h5 -o {o}/x.h5", "has schema version 0"),
    C("integrate", "truncated HDF5", "integrate {b}/truncated.h5 -o {o}/x.h5", "truncated or damaged"),
    C("integrate", "features of the wrong shape", "integrate {b}/bad_features.h5 -o {o}/x.h5",
      "'features' must be (60, 230) floats"),
    C("integrate", "no meshes", "integrate {b}/no_meshes.h5 -o {o}/x.h5", "it holds no meshes"),
    C("integrate", "many meshes to one .obj", "integrate {d} -o {o}/x.obj", "an .obj output holds one mesh but 60"),
    C("integrate", "--index out of range", "integrate {d} --index 60 -o {o}/x.obj", "--index 60 is out of range"),
    C("integrate", "--index negative", "integrate {d} --index -1 -o {o}/x.obj", "--index -1 is out of range"),
    C("integrate", "--limit 0", "integrate {d} --limit 0 -o {o}/x.h5", "--limit must be at least 1 (got 0)"),
    C("integrate", "--limit and --index", "integrate {d} --limit 3 --index 0 -o {o}/x.h5", "give one of them"),
    C("integrate", "unknown --split", "integrate {d} --split test -o {o}/x.h5", "has no split 'test' (it has: train, val)"),
    C("integrate", "--workers negative", "integrate {d} --workers -1 -o {o}/x.h5", "--workers must be 0 (auto) or more"),
    C("integrate", "unknown --device", "integrate {d} --method net --model {i} --device tpu -o {o}/x.h5",
      "unknown device 'tpu'"),
    C("integrate", "output not .h5/.obj", "integrate {d} -o {o}/x.txt", "must end in .h5 or .hdf5 or .obj"),
    C("integrate", "output is the input", "integrate {b}/g4.obj -o {b}/g4.obj", "is also an input"),

    # eval
    C("eval", "missing file", "eval {b}/missing.h5", "dataset file not found"),
    C("eval", "an OBJ", "eval {b}/g4.obj", "is not an HDF5 file"),
    C("eval", "no features yet", "eval {b}/raw.h5", "has no features yet"),
    C("eval", "older schema version", "eval {b}/old.h5", "has schema version 0"),
    C("eval", "infinite true vertex", "eval {b}/nan_vertices.h5 --split all", "mesh 2 has NaN or infinite vertices"),
    C("eval", "NaN feature", "eval {b}/nan_features.h5 --split all", "features contain NaN or infinite values"),
    C("eval", "unknown method", "eval {d} --methods gn,best", "unknown --method 'best'"),
    C("eval", "empty --methods", "eval {d} --methods ,", "--methods is empty"),
    C("eval", "net without --model", "eval {d} --methods net", "methods net and net+gn need --model INT.pt"),
    C("eval", "unused --model missing", "eval {d} --model {b}/missing.pt", "model file not found"),
    C("eval", "grid size not the model's", "eval {b}/size3.h5 --methods net --model {i}",
      "model was trained on 4x4 grids (230 features); this data has 3x3 grids"),
    C("eval", "--model carrying code", "eval {d} --methods net --model {b}/code_pickle.pt", "is refused"),
    C("eval", "--limit 0", "eval {d} --limit 0", "--limit must be at least 1 (got 0)"),
    C("eval", "unknown --split", "eval {d} --split test", "has no split 'test'"),
    C("eval", "no validation split", "eval {b}/no_val.h5", "has no split 'val' (it has: train)"),
    C("eval", "empty split", "eval {b}/no_train.h5 --split train", "split 'train' is empty"),
    C("eval", "--json not .json", "eval {d} --json {o}/s.txt", "must end in .json"),

    # issue 15: outputs that are inputs, or files the command did not make
    C("integrate", "-o a dataset integrate did not write", "integrate {d} -o {b}/grids.h5",
      "output {b}/grids.h5 exists and is a shapemesh dataset of 60 meshes, not meshes from 'shapemesh integrate': "
      "refusing to replace it (remove it, or choose another name)"),

    # issue 15: model files checked whole
    C("integrate", "--model without mean_length", "integrate {b}/g4.obj --method net --model {b}/no_mean.pt "
      "-o {o}/x.obj", "(missing mean_length)"),
    C("integrate", "NaN weights", "integrate {b}/g4.obj --method net --model {b}/nan_weights.pt -o {o}/x.obj",
      "nan_weights.pt is a damaged model file (its weights hold NaN or infinite values"),

    # issue 15: unwelded exports
    C("integrate", "--weld for a dataset", "integrate {d} --weld 0.01 -o {o}/x.h5",
      "--weld merges the vertices of an OBJ mesh"),

    # issue 15: features that are not their vertices'
    C("eval", "features in reversed order", "eval {b}/reversed.h5",
      "reversed.h5: the stored features are not those of the vertices"),
    C("eval", "features of other meshes", "eval {b}/shuffled.h5 --split all", "the stored features are not those of"),
]


@pytest.mark.parametrize("args, message, code", CASES)
def test_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code):
    check_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code)
