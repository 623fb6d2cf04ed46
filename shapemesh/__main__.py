"""``python -m shapemesh``: the ``shapemesh`` command, for launchers that run a module.

``torchrun --nproc-per-node 2 -m shapemesh train integrator DATA.h5 -o m.pt``
trains on two processes (see :mod:`shapemesh.nn.distributed`).
"""

from shapemesh.cli import main

if __name__ == "__main__":
    main()
