"""Bad input to interp, reconstruct and explore (the learned shape space).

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
    # interp
    C("interp", "A missing", "interp {b}/missing.obj {b}/g4.obj --model {i} -o {o}/s", "OBJ file not found"),
    C("interp", "B malformed", "interp {b}/g4.obj {b}/number.obj --model {i} -o {o}/s", "number.obj:2: not a number"),
    C("interp", "A triangles", "interp {b}/tri.obj {b}/g4.obj --model {i} -o {o}/s", "face 1 is a triangle"),
    C("interp", "A not a grid", "interp {b}/ell.obj {b}/g4.obj --model {i} -o {o}/s",
      "not a quad grid: 5 corner vertices, a grid has 4"),
    C("interp", "A a grid of another size", "interp {b}/strip.obj {b}/g4.obj --model {i} -o {o}/s",
      "A is a 1x2 grid but the model was trained on 4x4 grids"),
    C("interp", "A non-manifold", "interp {b}/nonmanifold.obj {b}/g4.obj --model {i} -o {o}/s", "not manifold"),
    C("interp", "B collapsed", "interp {b}/g4.obj {b}/collapsed.obj --model {i} -o {o}/s", "the mesh is degenerate"),
    C("interp", "B of another size", "interp {b}/g4.obj {b}/g5.obj --model {i} -o {o}/s",
      "B is a 5x5 grid but A (and the model) are 4x4"),
    C("interp", "grid size not the model's", "interp {b}/g5.obj {b}/g5.obj --model {i} -o {o}/s",
      "A is a 5x5 grid but the model was trained on 4x4 grids"),
    C("interp", "--steps 1", "interp {b}/g4.obj {b}/g4.obj --model {i} --steps 1 -o {o}/s",
      "--steps must be at least 2 (A and B themselves), got 1"),
    C("interp", "--steps 0", "interp {b}/g4.obj {b}/g4.obj --model {i} --steps 0 -o {o}/s", "--steps must be at least 2"),
    C("interp", "unknown --space", "interp {b}/g4.obj {b}/g4.obj --model {i} --space magic -o {o}/s",
      "unknown --space 'magic'"),
    C("interp", "latent space without an autoencoder", "interp {b}/g4.obj {b}/g4.obj --model {i} --space latent "
      "-o {o}/s", "--space latent needs an autoencoder model"),
    C("interp", "--method lm-thesis", "interp {b}/g4.obj {b}/g4.obj --model {i} --method lm-thesis -o {o}/s",
      "--method must be gn, net or net+gn for interpolation"),
    C("interp", "net without --model", "interp {b}/g4.obj {b}/g4.obj --method net -o {o}/s",
      "no 4x4 model in the model store"),
    C("interp", "--model carrying code", "interp {b}/g4.obj {b}/g4.obj --model {b}/code.pt -o {o}/s", "is refused"),
    C("interp", "--model not a torch file", "interp {b}/g4.obj {b}/g4.obj --model {b}/text.pt -o {o}/s",
      "is not a model file"),
    C("interp", "-o an existing file", "interp {b}/g4.obj {b}/g4.obj --model {i} -o {b}/notes.txt",
      "exists and is not a folder"),

    # reconstruct and explore (the learned shape space)
    C("reconstruct", "an integrator as --model", "reconstruct {b}/g4.obj --model {i}",
      "is an integrator model; reconstruct needs an autoencoder"),
    C("reconstruct", "grid size not the model's", "reconstruct {b}/g3.obj --model {a}",
      "the mesh is a 3x3 grid but the model was trained on 4x4 grids"),
    C("reconstruct", "no model in the store", "reconstruct {b}/g4.obj", "no 4x4 model in the model store"),
    C("reconstruct", "--method gn", "reconstruct {d} --model {a} --method gn", "--method must be net+gn or net"),
    C("reconstruct", "--split test", "reconstruct {d} --model {a} --split test", "--split must be val, train or all"),
    C("reconstruct", "output is the input", "reconstruct {d} --model {a} -o {d}", "is also an input"),
    C("reconstruct", "--weld on a dataset", "reconstruct {d} --model {a} --weld 0.1",
      "--weld merges the vertices of an OBJ mesh"),
    C("explore", "--directions 0", "explore {b}/g4.obj --model {a} --directions 0 -o {o}/e",
      "--directions must be at least 1"),
    C("explore", "--steps 0", "explore {b}/g4.obj --model {a} --steps 0 -o {o}/e", "--steps must be at least 1"),
    C("explore", "--extent -1", "explore {b}/g4.obj --model {a} --extent -1 -o {o}/e",
      "--extent must be a positive number"),
    C("explore", "--basis random", "explore {b}/g4.obj --model {a} --basis random -o {o}/e",
      "--basis must be one of data, jacobian"),
    C("explore", "an integrator as --model", "explore {b}/g4.obj --model {i} -o {o}/e",
      "is an integrator model; explore needs an autoencoder"),
    C("explore", "-o a file", "explore {b}/g4.obj --model {a} -o {b}/g4.obj", "exists and is not a folder"),
    # issue 27: explore -k, alternatives that meet constraints
    C("explore", "-k 0", "explore {b}/g4.obj -k 0 -o {o}/e", "-k must be at least 1 (got 0)"),
    C("explore", "--candidates below -k", "explore {b}/g4.obj -k 4 --candidates 2 -o {o}/e",
      "--candidates must be at least k = 4 (got 2)"),
    C("explore", "-k --max-stretch below 1", "explore {b}/g4.obj -k 2 --max-stretch 0.5 -o {o}/e",
      "--max-stretch must be a number >= 1 (got 0.5)"),
    C("explore", "--basis tangent with --model", "explore {b}/g4.obj --basis tangent --model {a} -o {o}/e",
      "--model goes with --basis data or jacobian; --basis tangent uses no model"),
    C("explore", "-k --basis sideways", "explore {b}/g4.obj -k 2 --basis sideways -o {o}/e",
      "--basis must be one of data, jacobian, tangent"),
    C("explore", "-k --hold out of range", "explore {b}/g4.obj --hold 99 -o {o}/e", "vertex 99 is out of range"),
    C("explore", "-k learned basis, no model in the store", "explore {b}/g4.obj -k 2 --basis data -o {o}/e",
      "no 4x4 model in the model store"),
    C("explore", "-k infeasible constraints", "explore {b}/g4.obj --hold corners --edge-length 0.001..0.002 "
      "-o {o}/e", "infeasible: the constraints cannot all hold", code=3),

    # issue 15: outputs that are inputs, or files the command did not make
    C("interp", "-o the inputs' folder", "interp {b}/st/step_000.obj {b}/st/step_002.obj --model {i} -o {b}/st",
      "output {b}/st/step_000.obj is also an input ({b}/st/step_000.obj): choose another -o folder"),
    C("interp", "-o a folder with a mesh interp did not write", "interp {b}/g4.obj {b}/g4.obj --model {i} "
      "-o {b}/mine", "output {b}/mine/step_001.obj exists and was not written by 'shapemesh interp': choose another"),

    # issue 15: unwelded exports
    C("interp", "unwelded export", "interp {b}/unwelded.obj {b}/g4.obj --model {i} -o {o}/s",
      "not an M x N quad grid: 64 vertices and 16 faces (an M x N grid has (M+1)(N+1) vertices and M N faces) "
      "(39 vertices coincide with another: the file looks unwelded"),

    # issue 28: counts refused up front, naming the command's flag; no file the user did not name replaced
    C("interp", "--steps 100000000", "interp {b}/g4.obj {b}/g4.obj --steps 100000000 -o {o}/s",
      "--steps 100000000 is too many: it makes 100000000 meshes, one OBJ file each (at most 10000); give at most "
      "10000"),
    C("explore", "--steps 100000", "explore {b}/g4.obj --model {a} --steps 100000 -o {o}/e",
      "--steps 100000 is too many: it makes 800004 meshes, one OBJ file each (at most 10000); give at most 1249"),
    C("interp", "-o a folder with the user's interp.json", "interp {b}/g4.obj {b}/g4.obj --steps 2 -o {b}/user_out",
      "output {b}/user_out/interp.json exists and was not written by 'shapemesh interp': choose another -o folder"),
    C("constrain", "default name over a hand-edited file", "constrain {b}/hand.obj --fix-point 0=0,0,0",
      "{b}/hand.constrained.obj exists and was not written by 'shapemesh constrain': refusing to replace a file you "
      "did not name (give -o OUT.obj, or remove it)"),
]


@pytest.mark.parametrize("args, message, code", CASES)
def test_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code):
    check_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code)
