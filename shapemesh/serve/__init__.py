"""``shapemesh serve``: a live design session over HTTP (the layer above :mod:`shapemesh.app`).

- :mod:`~shapemesh.serve.solver`: the one solver call, a constraints document on a mesh;
- :mod:`~shapemesh.serve.sessions`: independent, bounded sessions with undo and redo;
- :mod:`~shapemesh.serve.app`: the FastAPI application (JSON API, the page at ``/``);
- ``static/``: the page (plain ES modules, three.js vendored with its licence).

FastAPI and uvicorn are the ``serve`` extra: ``pip install 'shapemesh[serve]'``.
"""
