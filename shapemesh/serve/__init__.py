"""``shapemesh serve``: a live design session over HTTP (the layer above :mod:`shapemesh.app`).

- :mod:`~shapemesh.serve.sessions`: independent, bounded sessions with undo and redo, each edit one call
  of the app's :func:`~shapemesh.app.shape.solve` (the constraints document of docs/formats.md), started
  from the previous solution;
- :mod:`~shapemesh.serve.app`: the FastAPI application (JSON API, the page at ``/``);
- :mod:`~shapemesh.serve.run`: reading the mesh and model once, binding the port;
- ``static/``: the page (plain ES modules, three.js vendored with its licence).

FastAPI and uvicorn are the ``serve`` extra: ``pip install 'shapemesh[serve]'``.
"""
