import os

os.environ.setdefault("MUJOCO_GL", "egl")

if "PYTEST_XDIST_WORKER" in os.environ:  # `make test` runs one worker per core: one thread each
    import torch

    torch.set_num_threads(1)


def pytest_collection_modifyitems(items):
    """The end-to-end runs (``slow``, minutes each) first, the rest in file order after them:
    xdist hands tests out in this order, so a long run no longer starts last on one worker
    while the other idles (the three chain tests ran last, 440 s of the suite's 1015 s)."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
