import os

os.environ.setdefault("MUJOCO_GL", "egl")

if "PYTEST_XDIST_WORKER" in os.environ:  # `make test` runs one worker per core: one thread each
    import torch

    torch.set_num_threads(1)
