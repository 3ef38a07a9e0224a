"""Fig. 5.14's bins (pipeline/tasks/six_dof/report.py)."""

import numpy as np

from pipeline.tasks.six_dof.report import tilt_bins


def test_untilted_grasps_fill_the_bin_centred_on_zero_and_rates_are_per_bin():
    values = np.array([0.0, 0.0, 0.0, 0.12, -0.5, 0.7])
    reward = np.array([1.0, 0.0, 1.0, 1.0, 0.0, 1.0])
    centres, counts, rates = tilt_bins(values, reward)
    assert np.allclose(centres, np.linspace(-0.5, 0.5, 11))
    zero = int(np.argmin(np.abs(centres)))
    assert counts[zero] == 3 and np.isclose(rates[zero], 2 / 3)
    assert counts[zero + 1] == 1 and rates[zero + 1] == 1.0  # 0.12 rad: the bin of 0.1
    assert counts[0] == 1 and rates[0] == 0.0  # -0.5 at the crop
    assert counts[-1] == 1  # beyond the last edge: the end bin
    assert counts.sum() == len(values)
    assert np.isnan(rates[zero + 3])
