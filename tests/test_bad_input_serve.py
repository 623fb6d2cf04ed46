"""Bad input to serve: refused before the service starts.

Each case must give one line on stderr, a non-zero exit, no traceback and no file written (see
:func:`tests.conftest.check_bad_input`); docs/bad-input.md lists every case with the message it gives.
Bad requests to a running service are tests/test_serve.py's (each a 4xx with a message).
"""

from __future__ import annotations

import pytest

pytest.importorskip("fastapi")

from tests.conftest import C, check_bad_input  # noqa: E402

CASES = [
    C("serve", "missing mesh", "serve {b}/missing.obj --port 0", "OBJ file not found"),
    C("serve", "triangles", "serve {b}/tri.obj --port 0", "is a triangle"),
    C("serve", "not a grid", "serve {b}/ell.obj --port 0", "not a quad grid: 5 corner vertices, a grid has 4"),
    C("serve", "port out of range", "serve {b}/g4.obj --port 70000", "--port must lie in 0..65535 (got 70000)"),
    C("serve", "an integrator as --model", "serve {b}/g4.obj --model {i} --port 0",
      "is an integrator model; serve --model needs an autoencoder"),
    C("serve", "a host that is no address", "serve {b}/g4.obj --host no.such.host.invalid --port 0",
      "cannot listen on no.such.host.invalid:0"),
]


@pytest.mark.parametrize("args, message, code", CASES)
def test_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code):
    check_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code)
