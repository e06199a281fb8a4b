"""Where a training job finds its atlas map without ``--map``, and the one hand-mask threshold that
Python's data loading shares with the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from incusreg.data.atlas import SHIPPED_MAP, V2_NAME
from incusreg.data.cases import MASK_THRESHOLD, load_inputs, read_mask


def _cases_without_v2(shared_data, tmp_path, names=("5997",)):
    """The shared case folders linked into a folder with no coordmap/ beside them (a user's own cases)."""
    root = tmp_path / "mine" / "cases"
    root.mkdir(parents=True)
    for n in names:
        (root / n).symlink_to(shared_data / "cases" / n, target_is_directory=True)
    # the intrinsics live two folders above the case in the shared data
    (tmp_path / "mine" / "camera.json").write_text((shared_data / "camera.json").read_text())
    return [root / n for n in names]


def test_the_map_is_the_authors_v2_beside_the_cases(shared_data):
    cmap, cases = load_inputs([shared_data / "cases" / "5997"], None)
    assert cmap.source == f"computed on {shared_data / 'coordmap' / V2_NAME}"
    assert [c.name for c in cases] == ["5997"]


def test_without_the_v2_map_the_shipped_map_is_taken_and_said(shared_data, tmp_path):
    beside, _ = load_inputs([shared_data / "cases" / "5997"], None)
    cmap, _ = load_inputs(_cases_without_v2(shared_data, tmp_path), None)
    assert cmap.source.startswith(str(SHIPPED_MAP)) and "the shipped map" in cmap.source
    # the same map: the shipped one was exported by the run that trained on the v2 map
    assert cmap.id == beside.id
    assert np.allclose(np.nan_to_num(cmap.lat, nan=-1), np.nan_to_num(beside.lat, nan=-1), atol=1e-6)


def test_the_mask_threshold_is_the_clis(tmp_path):
    ramp = np.tile(np.arange(256, dtype=np.uint8), (4, 1))
    Image.fromarray(ramp).save(tmp_path / "m.png")
    m = read_mask(tmp_path / "m.png")
    assert MASK_THRESHOLD == 127
    assert m.dtype == bool and int(m.sum()) == 4 * 128  # 128 … 255 inside, as `incusreg pose --mask`


def test_a_hand_mask_selects_the_same_pixels_in_python_and_the_cli(shared_data, run_cli, tmp_path):
    """The same hand_mask.png through Python's loading and through `incusreg pose --mask`: the same
    visible pixels and the same pose from the pipeline."""
    import incusreg

    case = shared_data / "cases" / "5997"
    out = tmp_path / "pose.json"
    p = run_cli("pose", case / "frame.png", "--mesh", case / "ossicles.obj", "--camera", shared_data / "camera.json",
                "--mask", case / "hand_mask.png", "-o", out)
    assert p.returncode == 0, p.stderr
    cli = json.loads(out.read_text())["frames"][0]
    cmap, (c,) = load_inputs([case], SHIPPED_MAP)
    mask = read_mask(case / "hand_mask.png")
    assert int(mask.sum()) == int((np.asarray(Image.open(case / "hand_mask.png").convert("L")) > 127).sum())
    estimator = incusreg.Estimator()
    # the mask as read_mask gives it (0/1) and the PNG's grey values as they are (> 127 inside)
    raw = np.asarray(Image.open(case / "hand_mask.png").convert("L"))
    for given in (mask.astype(np.uint8), raw):
        py = estimator.estimate(c.frame, c.V, c.F, c.K, mask=given)
        assert py["visible_pixels"] == cli["visible_pixels"]
        assert py["bbox"] == cli["bbox"]
        assert py["found"] == cli["found"]
        if cli["found"]:
            assert np.allclose(py["cam_t_m2c"], cli["cam_t_m2c"], atol=1e-6)


@pytest.mark.parametrize("bad", ["not json", json.dumps({"north": 1})])
def test_a_bad_map_file_is_named(shared_data, tmp_path, bad):
    from incusreg.data.cases import CaseError

    (tmp_path / "m.json").write_text(bad)
    with pytest.raises(CaseError, match=r"map .*m\.json: cannot be read"):
        load_inputs([shared_data / "cases" / "5997"], tmp_path / "m.json")
