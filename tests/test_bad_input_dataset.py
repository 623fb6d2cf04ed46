"""Bad input to gen, featurize, info and render.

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
    # gen
    C("gen", "-n 0", "gen --size 4 -n 0 -o {o}/x.h5", "-n must be at least 1 (got 0)"),
    C("gen", "-n negative", "gen --size 4 -n -3 -o {o}/x.h5", "-n must be at least 1 (got -3)"),
    C("gen", "--size 1", "gen --size 1 -n 5 -o {o}/x.h5", "--size must be at least 2 (or MxN with sides at least 1 "
      "and 2; got 1x1)"),
    C("gen", "--val above -n", "gen --size 4 -n 5 --val 6 -o {o}/x.h5", "--val must lie in 0..5 (got 6)"),
    C("gen", "--modes 0", "gen --size 4 -n 5 --modes 0 -o {o}/x.h5", "--modes must be at least 1"),
    C("gen", "--amplitude nan", "gen --size 4 -n 5 --amplitude nan -o {o}/x.h5",
      "--amplitude must be >= 0 and finite (got nan)"),
    C("gen", "--inplane negative", "gen --size 4 -n 5 --inplane -1 -o {o}/x.h5", "--inplane must be >= 0 and finite (got -1.0)"),
    C("gen", "--decay inf", "gen --size 4 -n 5 --decay inf -o {o}/x.h5", "--decay must be >= 0 and finite (got inf)"),
    C("gen", "--lam 0", "gen --size 4 -n 5 --lam 0 -o {o}/x.h5", "--lam must be > 0 and finite (got 0.0)"),
    C("gen", "--seed negative", "gen --size 4 -n 5 --seed -1 -o {o}/x.h5", "--seed must be 0 or more (got -1)"),
    C("gen", "--align unknown", "gen --size 4 -n 5 --align best -o {o}/x.h5", "--align must be one of grid, pca"),
    C("gen", "output not .h5", "gen --size 4 -n 5 -o {o}/x.obj", "must end in .h5 or .hdf5"),
    C("gen", "output folder missing", "gen --size 4 -n 5 -o {o}/no/x.h5", "folder {o}/no does not exist"),
    C("gen", "too large for memory", "gen --size 100000 -n 5 -o {o}/x.h5", "out of memory", code=1),

    # featurize: files
    C("featurize", "missing file", "featurize {b}/missing.obj", "file not found: {b}/missing.obj"),
    C("featurize", "a folder", "featurize {b}/folder.obj", "is a folder, not a file"),
    C("featurize", "unknown file type", "featurize {b}/notes.txt", "unknown file type .txt"),
    C("featurize", "a model file", "featurize {i}", "featurize reads a dataset (.h5) or a quad mesh (.obj)"),
    C("featurize", "output not .h5", "featurize {b}/g4.obj -o {o}/x.obj", "must end in .h5 or .hdf5"),

    # featurize: malformed OBJ, with the line number
    C("featurize", "empty OBJ", "featurize {b}/empty.obj", "empty.obj: no faces"),
    C("featurize", "OBJ without faces", "featurize {b}/only_vertices.obj", "no faces (an OBJ mesh needs 'f' lines)"),
    C("featurize", "not a number", "featurize {b}/number.obj", "number.obj:2: not a number in vertex line"),
    C("featurize", "two coordinates", "featurize {b}/two_coords.obj", "two_coords.obj:2: a vertex needs three"),
    C("featurize", "NaN coordinate", "featurize {b}/nan.obj", "nan.obj:2: vertex coordinate is NaN or infinite"),
    C("featurize", "infinite coordinate", "featurize {b}/inf.obj", "inf.obj:2: vertex coordinate is NaN or inf"),
    C("featurize", "coordinate 1e400", "featurize {b}/huge.obj", "huge.obj:2: vertex coordinate is NaN or inf"),
    C("featurize", "coordinate 1e300", "featurize {b}/far.obj", "far.obj:2: vertex coordinate out of range (above 1e+30"),
    C("featurize", "bad index token", "featurize {b}/token.obj", "token.obj:26: bad vertex index 'seven'"),
    C("featurize", "index 0", "featurize {b}/index0.obj", "index0.obj:26: vertex index 0 (OBJ indices start at 1)"),
    C("featurize", "index out of range", "featurize {b}/range.obj", "range.obj:26: vertex index 99 but the file has 25"),
    C("featurize", "relative index too far", "featurize {b}/relative.obj", "relative.obj:26: relative index -99"),
    C("featurize", "index beyond int64", "featurize {b}/bigindex.obj", "bigindex.obj:26: vertex index 9999"),
    C("featurize", "face of two vertices", "featurize {b}/short_face.obj", "short_face.obj:26: a face needs at least"),
    C("featurize", "vertex twice in a face", "featurize {b}/twice.obj", "twice.obj:26: face uses a vertex twice"),
    C("featurize", "not UTF-8", "featurize {b}/binary.obj", "is not a text OBJ file (not UTF-8)"),

    # featurize: meshes that are not quad meshes
    C("featurize", "triangle", "featurize {b}/tri.obj", "tri.obj:4: face 1 is a triangle"),
    C("featurize", "n-gon", "featurize {b}/pent.obj", "pent.obj:6: face 1 is a 5-gon"),
    C("featurize", "quads and a triangle", "featurize {b}/mixed.obj", "mixed.obj:43: face 17 is a triangle"),
    C("featurize", "non-manifold", "featurize {b}/nonmanifold.obj", "nonmanifold.obj: the mesh is not manifold: an edge is shared by more than two"),
    C("featurize", "unused vertex", "featurize {b}/unused.obj", "unused.obj: vertex 25 belongs to no face"),
    C("featurize", "collapsed mesh", "featurize {b}/collapsed.obj", "the mesh is degenerate: vertices 0 and 1 of face 1"),

    # featurize: HDF5
    C("featurize", "not HDF5", "featurize {b}/text.h5", "text.h5 is not an HDF5 file"),
    C("featurize", "foreign HDF5", "featurize {b}/foreign.h5", "not a shapemesh dataset (no schema_version attribute)"),
    C("featurize", "older schema version", "featurize {b}/old.h5", "has schema version 0; this shapemesh reads version 1"),
    C("featurize", "truncated HDF5", "featurize {b}/truncated.h5", "cannot be opened as HDF5 (truncated or damaged?)"),
    C("featurize", "infinite vertex", "featurize {b}/nan_vertices.h5 -o {o}/x.h5", "mesh 2 has NaN or infinite vertices"),
    C("featurize", "collapsed mesh in a dataset", "featurize {b}/collapsed_mesh.h5 -o {o}/x.h5",
      "mesh 1 is degenerate (coincident vertices"),
    C("featurize", "faces out of range", "featurize {b}/bad_faces.h5 -o {o}/x.h5", "its faces do not fit its 25 vertices"),
    C("featurize", "split out of range", "featurize {b}/bad_split.h5 -o {o}/x.h5", "split/val must list mesh indices"),
    C("featurize", "no meshes", "featurize {b}/no_meshes.h5 -o {o}/x.h5", "not a valid shapemesh dataset: it holds no "
      "meshes"),
    C("featurize", "vertices not numbers", "featurize {b}/text_vertices.h5 -o {o}/x.h5",
      "'vertices' must hold floats and 'faces' integers"),
    C("featurize", "settings not JSON", "featurize {b}/bad_settings.h5 -o {o}/x.h5", "'settings' attribute is not JSON"),

    # info
    C("info", "missing file", "info {b}/missing.h5", "file not found"),
    C("info", "unknown file type", "info {b}/notes.txt", "unknown file type .txt"),
    C("info", "malformed OBJ", "info {b}/number.obj", "number.obj:2: not a number"),
    C("info", "not HDF5", "info {b}/text.h5", "is not an HDF5 file"),
    C("info", "older schema version", "info {b}/old.h5", "has schema version 0"),
    C("info", "truncated HDF5", "info {b}/truncated.h5", "truncated or damaged"),
    C("info", "features of the wrong shape", "info {b}/bad_features.h5", "'features' must be (60, 230) floats"),
    C("info", "pickle carrying code (torch.save)", "info {b}/code.pt", "is refused: it holds pickled code or objects"),
    C("info", "pickle carrying code (pickle.dump)", "info {b}/code_pickle.pt", "is refused: it holds pickled code"),
    C("info", "not a torch file", "info {b}/text.pt", "is not a model file (not a torch file, or damaged)"),
    C("info", "truncated model", "info {b}/truncated.pt", "is not a model file (not a torch file, or damaged)"),
    C("info", "a dict, not a model", "info {b}/foreign.pt", "foreign.pt is not a shapemesh model file"),
    C("info", "a list, not a model", "info {b}/list.pt", "is not a model file (holds a list, not a dict)"),
    C("info", "a training checkpoint", "info {b}/checkpoint.pt", "it looks like a training checkpoint"),
    C("info", "newer model version", "info {b}/future.pt", "is a version 2 model file; this shapemesh reads version 1"),
    C("info", "weights not fitting the config", "info {b}/damaged.pt", "is a damaged model file"),

    # render
    C("render", "missing file", "render {b}/missing.obj -o {o}/p.png", "file not found"),
    C("render", "malformed OBJ", "render {b}/number.obj -o {o}/p.png", "number.obj:2: not a number"),
    C("render", "triangles", "render {b}/tri.obj -o {o}/p.png", "face 1 is a triangle"),
    C("render", "infinite vertex", "render {b}/nan_vertices.h5 --index 2 -o {o}/p.png", "NaN or infinite"),
    C("render", "--index out of range", "render {d} --index 60 -o {o}/p.png", "mesh index out of range: the file holds 60"),
    C("render", "--index negative", "render {d} --index -1 -o {o}/p.png", "mesh index out of range"),
    C("render", "--count 0", "render {d} --count 0 -o {o}/p.png", "--count must be at least 1 (got 0)"),
    C("render", "output not .png", "render {d} -o {o}/p.jpg", "must end in .png"),
    C("render", "a model file", "render {i} -o {o}/p.png", "render draws .obj meshes and .h5 datasets"),

    # issue 15: outputs that are inputs, or files the command did not make
    C("featurize", "OBJ beside a dataset of its name", "featurize {b}/grids.obj",
      "{b}/grids.h5 exists and is not the output of an earlier 'featurize grids.obj' (a dataset of 60 meshes): "
      "give -o OUT.h5"),
    C("gen", "-o someone else's HDF5 file", "gen --size 4 -n 5 -o {b}/foreign.h5",
      "output {b}/foreign.h5 exists and is an HDF5 file that is no shapemesh dataset, not a shapemesh dataset"),
    C("gen", "-o a folder", "gen --size 4 -n 5 -o {b}/dir.h5", "cannot write {b}/dir.h5: it is a folder"),

    # issue 15: model files checked whole
    C("info", "integrator without mean_length", "info {b}/no_mean.pt",
      "no_mean.pt is not a complete shapemesh integrator model file (missing mean_length)"),
    C("info", "huge config", "info {b}/huge.pt", "huge.pt is a damaged model file (its config declares more than "
      "500,000,000 weights)"),
    C("info", "config out of range", "info {b}/huge_layers.pt", "its config's layers = 1000000000000 is out of range"),

    # issue 15: far coordinates, data outside the file
    C("render", "coordinates near 1e200", "render {b}/far_vertices.h5 --index 2 -o {o}/p.png",
      "far_vertices.h5: mesh 2 has coordinates out of range (above 1e+30 in size)"),
    C("info", "HDF5 external storage", "info {b}/external.h5", "external.h5 is refused: its dataset 'vertices' keeps "
      "its data in another file ({b}/secret.bin, HDF5 external storage)"),
    C("featurize", "HDF5 external storage", "featurize {b}/external.h5 -o {o}/x.h5", "external.h5 is refused"),
    C("render", "HDF5 external storage", "render {b}/external.h5 -o {o}/p.png", "external.h5 is refused"),
    C("info", "HDF5 virtual dataset", "info {b}/virtual.h5", "virtual.h5 is refused: its dataset 'vertices' is a "
      "virtual dataset, made of data in other files"),

    # issue 15: unwelded exports
    C("featurize", "--weld negative", "featurize {b}/unwelded.obj --weld -1 -o {o}/x.h5",
      "--weld must be a positive number (got -1.0)"),
    C("featurize", "--weld too large", "featurize {b}/unwelded.obj --weld 1.5 -o {o}/x.h5",
      "unwelded.obj:65: with --weld 1.5, face 1 loses a corner (two of its vertices merge): give a smaller"),

    # issue 28: regular files only, read in bounded memory; HDF5 declarations checked against the file
    C("info", "a FIFO", "info {b}/pipe.obj", "file is not a regular file (a FIFO): {b}/pipe.obj"),
    C("featurize", "/dev/zero", "featurize /dev/zero -o {o}/x.h5", "file is not a regular file (a character "
      "device): /dev/zero"),
    C("info", "a line over 1 MB", "info {b}/long_line.obj", "long_line.obj:1: a line longer than 1 MB: not an OBJ "
      "mesh's"),
    C("info", "HDF5 declaring 3e8 rows", "info {b}/big_split.h5", "big_split.h5 is refused: its dataset "
      "'split/train' declares (300000000,) (2.4 GB) but the file holds"),
    C("info", "HDF5 chunks of 512 MB", "info {b}/big_chunks.h5", "big_chunks.h5 is refused: its dataset 'extra' "
      "has chunks of (67108864,) (536.9 MB; at most 268.4 MB)"),
    C("info", "HDF5 groups 20 deep", "info {b}/deep.h5", "deep.h5 is refused: its groups nest deeper than 16 levels"),
]


@pytest.mark.parametrize("args, message, code", CASES)
def test_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code):
    check_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code)
