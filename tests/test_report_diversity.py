"""scripts/report.py's Fig. 4a noise: standard errors and paired differences on hand-computed spreads."""

import numpy as np
import pytest

from tests.scripts import load_script


def test_paired_spreads_hand_computed():
    ours = np.array([0.04, 0.05, 0.03, 0.06])
    deepsyn = np.array([0.05, 0.04, 0.04, 0.04])
    out = load_script("report").paired_spreads({"ours": ours, "deepsyn": deepsyn})
    assert out["contents"] == 4
    assert out["ours"]["mean_m"] == pytest.approx(0.045)
    # std (ddof 1) of 0.04, 0.05, 0.03, 0.06 is sqrt(0.0005 / 3); over sqrt(4)
    assert out["ours"]["se_m"] == pytest.approx(np.sqrt(0.0005 / 3) / 2)
    # differences -0.01, 0.01, -0.01, 0.02: mean 0.0025, higher on 2 of 4
    assert out["deepsyn"]["ours_minus_m"] == pytest.approx(0.0025)
    assert out["deepsyn"]["ours_minus_se_m"] == pytest.approx(np.std([-0.01, 0.01, -0.01, 0.02], ddof=1) / 2)
    assert out["deepsyn"]["ours_higher_share"] == 0.5
    assert "ours_minus_m" not in out["ours"]
