"""shapemesh.errors: a message names parameters for Python callers, and the command line says their flags."""

from __future__ import annotations

import pickle

import pytest

from shapemesh.errors import ParameterError, ShapemeshError, flag_of, mention, plain, spelled


def test_a_mention_is_the_name_for_python_and_the_flag_for_the_command_line():
    e = ShapemeshError(f"training diverged at epoch 3; try a smaller {mention('lr')} or {mention('max_stretch')}")
    assert str(e) == "training diverged at epoch 3; try a smaller lr or max_stretch"
    assert e.as_flag() == e.spelled() == "training diverged at epoch 3; try a smaller --lr or --max-stretch"
    assert e.as_flag({"lr": "-l"}) == "training diverged at epoch 3; try a smaller -l or --max-stretch"
    with pytest.raises(ShapemeshError, match="^training diverged at epoch 3; try a smaller lr or max_stretch$"):
        raise e


def test_a_parameter_error_names_its_parameter_and_those_it_mentions():
    e = ParameterError("method", f"net needs {mention('model')} INT.pt")
    assert str(e) == "method net needs model INT.pt" and e.param == "method"
    assert e.as_flag() == "--method net needs --model INT.pt"
    assert e.spelled() == "method net needs --model INT.pt"  # the service's spelling: its subject by name
    assert ParameterError("count", "must be at least 1").as_flag({"count": "-n"}) == "-n must be at least 1"


def test_text_without_mentions_is_unchanged():
    text = 'a JSON object {"version": 1} and a path a_b.obj --not-a-mention'
    assert plain(text) == spelled(text) == text
    assert str(ShapemeshError(text)) == ShapemeshError(text).as_flag() == text
    assert flag_of("nproc_per_node") == "--nproc-per-node" and flag_of("k", {"k": "-k"}) == "-k"


def test_a_mention_survives_pickling_and_re_raising():
    """Errors cross process boundaries (integration workers) and are re-raised as objects."""
    e = pickle.loads(pickle.dumps(ShapemeshError(f"with {mention('weld')} 0.01, face 3 loses a corner")))
    assert str(e) == "with weld 0.01, face 3 loses a corner"
    assert e.as_flag() == "with --weld 0.01, face 3 loses a corner"
    e = pickle.loads(pickle.dumps(ParameterError("method", f"net needs {mention('model')}")))
    assert str(e) == "method net needs model" and e.as_flag() == "--method net needs --model"
