"""The tracker library's weights: factors per name pattern, the script that applies them, the held standing keyframe."""

from __future__ import annotations

import numpy as np
import pytest

from hsn_sim.envs.library import MotionLibrary
from tests.scripts import load_script


@pytest.fixture(scope="module")
def library() -> MotionLibrary:
    return MotionLibrary.packaged()  # 5 walks and 5 runs, weight 1 each


def test_factors_multiply_the_weights_of_the_clips_they_name(library):
    runs = np.array(["run" in c.name for c in library.clips])
    assert runs.sum() == 5 and library.weights.tolist() == [1.0] * 10
    out = library.reweighted({"run": 4.0, library.clips[0].name: 0.5})
    expected = np.where(runs, 4.0, 1.0)
    expected[0] *= 0.5
    np.testing.assert_array_equal(out.weights, expected)
    assert out.clips is library.clips and library.weights.tolist() == [1.0] * 10  # the original stays
    with pytest.raises(ValueError, match="no clip name contains 'dance'"):
        library.reweighted({"dance": 2.0})
    with pytest.raises(ValueError, match="non-negative number"):
        library.reweighted({"run": -1.0})


def test_the_script_writes_the_reweighted_library(library, tmp_path, capsys):
    script = load_script("reweight_library")
    library.save(tmp_path / "lib.npz")
    assert script.main([str(tmp_path / "lib.npz"), "-o", str(tmp_path / "out.npz"), "--scale", "run=3"]) == 0
    assert "5 clips, weight share 0.500 -> 0.750" in capsys.readouterr().out
    np.testing.assert_array_equal(
        MotionLibrary.load(tmp_path / "out.npz").weights, [3.0 if "run" in c.name else 1.0 for c in library.clips]
    )


def test_the_training_library_holds_the_standing_keyframe_beside_the_datas_standing_frames(imported, tmp_path):
    from hsn_sim.envs.tracking.references import standing_pose
    from hsn_sim.rl.libraries import KEYFRAME_SHARE, STANDING_SECONDS, build_tracker_library

    library = build_tracker_library(imported[0], "train", tmp_path / "lib.npz", standing=3, max_clips=12, progress=False)
    names = [c.name for c in library.clips]
    data_standing = [i for i, n in enumerate(names) if n.startswith("standing:") and n != "standing:keyframe"]
    assert len(data_standing) == 3 and names[-1] == "standing:keyframe"
    keyframe = library.clips[-1]
    np.testing.assert_array_equal(keyframe.qpos, np.repeat(standing_pose()[None], len(keyframe), axis=0))
    assert len(keyframe) == round(STANDING_SECONDS * 30)
    frames = len(keyframe)  # every held clip is as long
    assert library.weights[-1] == KEYFRAME_SHARE * 3 * frames  # a tenth of the three data standing clips' weight
    np.testing.assert_array_equal(library.weights[data_standing], frames)
