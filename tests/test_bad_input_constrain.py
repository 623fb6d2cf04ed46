"""Bad input to constrain.

Each case must give one line on stderr, a non-zero exit, no traceback and
no file written. It runs one command line through typer's CliRunner on the folder of
broken files of :func:`tests.conftest.bad`; :func:`tests.conftest.check_bad_input`
says what each checks. docs/bad-input.md lists every case with the message it gives.
"""

from __future__ import annotations

import pytest

from tests.conftest import DATA, C, check_bad_input

# {b}: the folder of broken files; {d}: the tiny 4x4 dataset; {i}, {a}: its integrator and autoencoder;
# {o}: an empty output folder.
CASES = [
    # constrain
    C("constrain", "missing mesh", "constrain {b}/missing.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj",
      "OBJ file not found"),
    C("constrain", "triangles", "constrain {b}/tri.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj", "is a triangle"),
    C("constrain", "not a grid", "constrain {b}/ell.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj",
      "not a quad grid: 5 corner vertices, a grid has 4"),
    C("constrain", "grid of another size", "constrain {b}/strip.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj",
      "the mesh is a 1x2 grid but the model was trained on 4x4 grids"),
    C("constrain", "non-manifold", "constrain {b}/nonmanifold.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj",
      "not manifold"),
    C("constrain", "collapsed mesh", "constrain {b}/collapsed.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj",
      "the mesh is degenerate"),
    C("constrain", "grid size not the model's", "constrain {b}/g5.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj",
      "the mesh is a 5x5 grid but the model was trained on 4x4 grids"),
    C("constrain", "an integrator as --model", "constrain {b}/g4.obj --model {i} --fix-point 0=0,0,0 -o {o}/c.obj",
      "an integrator model; --method auto needs an autoencoder"),
    C("constrain", "--model carrying code", "constrain {b}/g4.obj --model {b}/code.pt --fix-point 0=0,0,0 "
      "-o {o}/c.obj", "is refused"),
    C("constrain", "two planes without selections", "constrain {b}/g4.obj --fix-plane x=0 --fix-plane y=1 --row 0 "
      "-o {o}/c.obj", "2 --fix-plane options have no selection of their own"),
    C("constrain", "vertex on two parallel planes", "constrain {b}/g4.obj --fix-plane 1,1,0=0:row=0 "
      "--fix-plane 1,1,0=1:column=0 -o {o}/c.obj", "vertex 0 is on two parallel planes"),
    C("constrain", "--method latent without a model", "constrain {b}/g4.obj --method latent --fix-point 0=0,0,1 "
      "-o {o}/c.obj", "no 4x4 model in the model store"),
    C("constrain", "--fix-point two numbers", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0 -o {o}/c.obj",
      "--fix-point '0=0,0': expected I=x,y,z"),
    C("constrain", "--fix-point not numbers", "constrain {b}/g4.obj --model {a} --fix-point 0=a,b,c -o {o}/c.obj",
      "expected I=x,y,z"),
    C("constrain", "--fix-point nan", "constrain {b}/g4.obj --model {a} --fix-point 0=nan,0,0 -o {o}/c.obj",
      "expected I=x,y,z"),
    C("constrain", "--fix-point negative vertex", "constrain {b}/g4.obj --model {a} --fix-point -1=0,0,0 "
      "-o {o}/c.obj", "expected I=x,y,z"),
    C("constrain", "--fix-point vertex out of range", "constrain {b}/g4.obj --model {a} --fix-point 25=0,0,0 "
      "-o {o}/c.obj", "vertex 25 is out of range: the mesh has 25 vertices (0..24)"),
    C("constrain", "--fix-point 1e400", "constrain {b}/g4.obj --model {a} --fix-point 0=1e400,0,0 -o {o}/c.obj",
      "--fix-point '0=1e400,0,0': 1e400 is out of range (coordinates up to 1e+30 in magnitude)"),
    C("constrain", "--fix-point 1e300", "constrain {b}/g4.obj --model {a} --fix-point 0=1e300,0,0 -o {o}/c.obj",
      "1e300 is out of range"),
    C("constrain", "--fix-point vertex beyond int64", "constrain {b}/g4.obj --model {a} "
      "--fix-point 99999999999999999999999=0,0,0 -o {o}/c.obj",
      "vertex 99999999999999999999999 is out of range"),
    C("constrain", "--fix-plane 1e300", "constrain {b}/g4.obj --model {a} --fix-plane x=1e300 --row 0 -o {o}/c.obj",
      "1e300 is out of range"),
    C("constrain", "--move-point huge", "constrain {b}/g4.obj --model {a} --move-point 0=1e31,0,0 -o {o}/c.obj",
      "--move-point '0=1e31,0,0': 1e31 is out of range"),
    C("constrain", "contradictory points", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 --fix-point 0=1,0,0 "
      "-o {o}/c.obj", "contradictory constraints: vertex 0 x is fixed to 0 by '--fix-point 0=0,0,0' and to 1"),
    C("constrain", "point against plane", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 --fix-plane x=1 "
      "--row 0 -o {o}/c.obj", "contradictory constraints: vertex 0 x is fixed to 0"),
    C("constrain", "--fix-plane unknown axis", "constrain {b}/g4.obj --model {a} --fix-plane w=1 --row 0 -o {o}/c.obj",
      "unknown axis 'w'; use x, y or z"),
    C("constrain", "--fix-plane syntax", "constrain {b}/g4.obj --model {a} --fix-plane x<1 --row 0 -o {o}/c.obj",
      "--fix-plane 'x<1': expected AXIS=VALUE"),
    C("constrain", "--fix-plane nan", "constrain {b}/g4.obj --model {a} --fix-plane x=nan --row 0 -o {o}/c.obj",
      "expected AXIS=VALUE"),
    C("constrain", "--fix-plane without rows", "constrain {b}/g4.obj --model {a} --fix-plane x=1 -o {o}/c.obj",
      "--fix-plane needs exactly one of --row R"),
    C("constrain", "--row and --vertices", "constrain {b}/g4.obj --model {a} --fix-plane x=1 --row 0 --vertices 1,2 "
      "-o {o}/c.obj", "--fix-plane needs exactly one of"),
    C("constrain", "--row out of range", "constrain {b}/g4.obj --model {a} --fix-plane x=1 --row 5 -o {o}/c.obj",
      "--row 5 is out of range: the mesh has rows 0..4"),
    C("constrain", "--row negative", "constrain {b}/g4.obj --model {a} --fix-plane x=1 --row -1 -o {o}/c.obj",
      "--row -1 is out of range"),
    C("constrain", "--vertices out of range", "constrain {b}/g4.obj --model {a} --fix-plane x=1 --vertices 1,99 "
      "-o {o}/c.obj", "vertex 99 is out of range"),
    C("constrain", "--vertices syntax", "constrain {b}/g4.obj --model {a} --fix-plane x=1 --vertices 1;2 -o {o}/c.obj",
      "--vertices '1;2': expected comma-separated vertex indices"),
    C("constrain", "--row without --fix-plane", "constrain {b}/g4.obj --model {a} --row 0 -o {o}/c.obj",
      "go with a --fix-plane AXIS=VALUE"),
    C("constrain", "--weight negative", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 --weight -1 -o {o}/c.obj",
      "--weight must be a positive number"),
    C("constrain", "--weight nan", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 --weight nan -o {o}/c.obj",
      "--weight must be a positive number"),
    C("constrain", "output not .obj", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.txt",
      "must end in .obj"),
    C("constrain", "--report not .json", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj "
      "--report {o}/r.txt", "must end in .json"),
    C("constrain", "--png not .png", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj "
      "--png {o}/p.jpg", "must end in .png"),
    C("constrain", "output is the input", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 -o {b}/g4.obj",
      "is also an input"),

    # issue 15: model files checked whole
    C("constrain", "autoencoder embedding another size's integrator", "constrain {b}/g4.obj --model {b}/ae_mixed.pt "
      "--fix-point 0=0,0,0 -o {o}/c.obj", "ae_mixed.pt is a damaged model file (it embeds an integration network "
      "for 3x3 grids (124 features), but the autoencoder is for 4x4 grids (230 features))"),
    C("constrain", "NaN autoencoder", "constrain {b}/g4.obj --model {b}/nan_ae.pt --fix-point 0=0,0,0 -o {o}/c.obj",
      "nan_ae.pt is a damaged model file (its weights hold NaN or infinite values"),

    # issue 28: the constraint solver's degenerate cases, refused in one line (they ended in
    # "LinAlgError: SVD did not converge", or numpy warnings and "shrunk by a factor of inf")
    C("constrain", "flat grid's row onto a plane across it, held (--motion none)", "constrain {b}/g4.obj "
      "--method project --fix-plane x=0.3:row=0 --motion none -o {o}/c.obj",
      "the constraints put both ends of edge 0-1 at one point ('--fix-plane x=0.3:row=0'): 4 edges of the mesh "
      "collapse where the constraints meet it; constrain fewer vertices onto one plane, or planes that cross the "
      "rows; with motion 'none' the mesh cannot turn to meet them, let it (--motion upright or rigid)"),
    C("constrain", "flat grid's row onto a plane across it (--motion translation)", "constrain {b}/g4.obj "
      "--method project --fix-plane x=0.3:row=0 --motion translation -o {o}/c.obj",
      "with motion 'translation' the mesh cannot turn to meet them"),
    C("constrain", "three rows onto one plane", f"constrain {DATA}/hypar.obj --method project "
      "--fix-plane x=0.3:row=0 --fix-plane x=0.3:row=1 --fix-plane x=0.3:row=2 -o {o}/c.obj",
      "the constraints put both ends of edge 4-13 at one point ('--fix-plane x=0.3:row=0', "
      "'--fix-plane x=0.3:row=1')"),
    C("constrain", "near-zero normal (a plane 1e20 away)", "constrain {b}/g4.obj --method project "
      "--fix-plane 1e-20,0,0=1:row=0 -o {o}/c.obj", "'--fix-plane 1e-20,0,0=1:row=0': its target lies 1e+20 from "
      "the origin, where coordinates are resolved only to 2.2e+04, coarser than the tolerance"),
    C("constrain", "two vertices fixed to one point", "constrain {b}/g4.obj --method project --fix-point 0=1,1,1 "
      "--fix-point 3=1,1,1 -o {o}/c.obj", "contradictory constraints: vertices 0 and 3 are both fixed to (1, 1, 1) "
      "('--fix-point 0=1,1,1', '--fix-point 3=1,1,1'): two vertices of a mesh cannot be at one point"),
    C("constrain", "--max-fold negative", "constrain {b}/g4.obj --method project --fix-point 0=0,0,0 --max-fold -1 "
      "-o {o}/c.obj", "--max-fold must be a number of degrees >= 0"),
    C("constrain", "--up w", "constrain {b}/g4.obj --method project --fix-point 0=0,0,0 --up w -o {o}/c.obj",
      "--up must be one of x, y, z"),

    # issue 15: unwelded exports
    C("constrain", "unwelded export", "constrain {b}/unwelded.obj --fix-point 0=0,0,0 -o {o}/c.obj",
      "the file looks unwelded, each face with its own corners, as some CAD exports write it; --weld"),

    # issue 25: the kinds beyond points and planes, and the constraints file
    C("constrain", "--planar faces out of range", "constrain {b}/g4.obj --planar faces=0,99 -o {o}/c.obj",
      "--planar faces=0,99: face 99 is out of range: the mesh has 16 faces (0..15)"),
    C("constrain", "--planar face row out of range", "constrain {b}/g4.obj --planar rows=4 -o {o}/c.obj",
      "--planar rows=4: face row 4 is out of range: the mesh has face rows 0..3"),
    C("constrain", "--planar rows not numbers", "constrain {b}/g4.obj --planar rows=a -o {o}/c.obj",
      "--planar rows=a: expected comma-separated rows"),
    C("constrain", "--edge-length syntax", "constrain {b}/g4.obj --edge-length 1 -o {o}/c.obj",
      "--edge-length '1': expected MIN..MAX, e.g. --edge-length 0.9..1.1"),
    C("constrain", "--edge-ratio min above max", "constrain {b}/g4.obj --edge-ratio 1.1..0.9 -o {o}/c.obj",
      "--edge-ratio '1.1..0.9': needs 0 <= MIN <= MAX and MAX > 0"),
    C("constrain", "edge bounds that exclude each other", "constrain {b}/g4.obj --edge-length 2..3 "
      "--edge-ratio 0.9..1.1 -o {o}/c.obj", "contradictory constraints: edge 0-1 must be at least 2 long by "
      "'--edge-length 2..3' and at most 1.1 by '--edge-ratio 0.9..1.1'"),
    C("constrain", "--on-curve syntax", "constrain {b}/g4.obj --on-curve diagonal=1 -o {o}/c.obj",
      "--on-curve 'diagonal=1': expected row=R or column=C"),
    C("constrain", "--on-curve row out of range", "constrain {b}/g4.obj --on-curve row=9 -o {o}/c.obj",
      "--on-curve row=9: row 9 is out of range: the mesh has rows 0..4"),
    C("constrain", "--mirror unknown axis", "constrain {b}/g4.obj --mirror w=1 -o {o}/c.obj",
      "--mirror 'w=1': unknown axis 'w'"),
    C("constrain", "--mirror plane no grid symmetry pairs", "constrain {b}/g4.obj --mirror x=100 -o {o}/c.obj",
      "--mirror x=100: no symmetry of the grid pairs the mesh with its mirror image"),
    C("constrain", "--hold syntax", "constrain {b}/g4.obj --hold corner -o {o}/c.obj",
      "--hold corner: expected comma-separated vertex indices or 'corners'"),
    C("constrain", "--close-to missing", "constrain {b}/g4.obj --close-to {b}/missing.obj -o {o}/c.obj",
      "not found"),
    C("constrain", "--close-to another grid", "constrain {b}/g4.obj --close-to {b}/g3.obj -o {o}/c.obj",
      "the reference {b}/g3.obj has 16 vertices, the mesh 25: closeness is vertex to vertex"),
    C("constrain", "--close-to negative weight", "constrain {b}/g4.obj --close-to {b}/g4.obj:-1 -o {o}/c.obj",
      "the weight must be a number >= 0"),
    C("constrain", "--fairness negative", "constrain {b}/g4.obj --fairness -1 -o {o}/c.obj",
      "--fairness must be a number >= 0"),
    C("constrain", "--constraints missing", "constrain {b}/g4.obj --constraints {b}/none.json -o {o}/c.obj",
      "constraints file not found"),
    C("constrain", "--constraints not JSON", "constrain {b}/g4.obj --constraints {b}/c_notjson.json -o {o}/c.obj",
      "c_notjson.json is not JSON"),
    C("constrain", "--constraints version 2", "constrain {b}/g4.obj --constraints {b}/c_v2.json -o {o}/c.obj",
      "'version' must be 1 (got 2)"),
    C("constrain", "--constraints unknown kind", "constrain {b}/g4.obj --constraints {b}/c_kind.json -o {o}/c.obj",
      "constraints[0]: unknown kind 'planer'"),
    C("constrain", "--constraints unknown key", "constrain {b}/g4.obj --constraints {b}/c_key.json -o {o}/c.obj",
      "constraints[0] (planar): unknown key 'face'"),
    C("constrain", "--constraints min above max", "constrain {b}/g4.obj --constraints {b}/c_range.json "
      "-o {o}/c.obj", "constraints[0] (edge-length): 'min' 2 is above 'max' 1"),
    C("constrain", "--constraints two selections", "constrain {b}/g4.obj --constraints {b}/c_select.json "
      "-o {o}/c.obj", "constraints[0] (point): give one selection, not row and column"),
]


@pytest.mark.parametrize("args, message, code", CASES)
def test_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code):
    check_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code)
