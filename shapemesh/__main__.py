"""The ``shapemesh`` command's entry point: the console script's, and ``python -m shapemesh``'s.

``torchrun --nproc-per-node 2 -m shapemesh train integrator DATA.h5 -o m.pt``
trains on two processes (see :mod:`shapemesh.nn.distributed`).
"""

import os


def main() -> None:
    """Run the ``shapemesh`` command (:func:`shapemesh.cli.main`), numpy's BLAS on one thread.

    ``OPENBLAS_NUM_THREADS`` counts only before numpy loads, and ``shapemesh.cli`` loads it: set here, first,
    OpenBLAS starts no threads at all (set later, by :func:`shapemesh.cli.common.one_blas_thread`, it has
    started them, and each command start cost 0.1-0.15 s more CPU; docs/benchmarks.md, "Start-up"). The
    user's own setting wins (``OPENBLAS_NUM_THREADS``, or an ``OMP_NUM_THREADS`` above 1); why one thread is
    that function's docstring.
    """
    if "OPENBLAS_NUM_THREADS" not in os.environ and os.environ.get("OMP_NUM_THREADS", "1") == "1":
        os.environ["OPENBLAS_NUM_THREADS"] = "1"
    from shapemesh.cli import main as cli_main

    cli_main()


if __name__ == "__main__":
    main()
