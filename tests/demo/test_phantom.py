"""`python -m incusreg.phantom`: a seeded run is reproducible (both networks' initial weights are
drawn from the seed, not from torch's per-process default seed), and a run continued from a checkpoint
starts from its weights."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")

from onnx import numpy_helper  # noqa: E402

from incusreg.demo.phantom import PhantomConfig, train_phantom  # noqa: E402


def weights(path):
    return [numpy_helper.to_array(t).tobytes() for t in onnx.load(str(path)).graph.initializer]


def test_a_seeded_phantom_run_gives_the_same_networks(tmp_path):
    runs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        s = train_phantom(PhantomConfig(out=out, samples=4, locator_samples=2, max_steps=1, threads=1))
        assert s["coordmap"]["steps"] == s["locator"]["steps"] == 1
        runs.append(out)
        torch.manual_seed(1234 + k)  # whatever torch's global state, the next run draws the same weights
    for name in ("phantom_coordmap.onnx", "phantom_locator.onnx"):
        assert weights(runs[0] / name) == weights(runs[1] / name), name
    assert (runs[0] / "phantom_map.json").read_bytes() == (runs[1] / "phantom_map.json").read_bytes()


def test_a_run_continued_from_a_checkpoint_starts_from_its_weights(tmp_path):
    first = tmp_path / "first"
    train_phantom(PhantomConfig(out=first, samples=4, max_steps=2, networks=("coordmap",), threads=1))
    ckpt = first / "checkpoints" / "phantom_coordmap.pt"
    # zero further steps, another seed (other crops, other fresh weights): the export is the checkpoint's
    again = tmp_path / "again"
    s = train_phantom(PhantomConfig(out=again, samples=4, coordmap_steps=0, networks=("coordmap",), threads=1,
                                    seed=7, coordmap_init=ckpt))
    assert s["coordmap"]["init"] == {"checkpoint": str(ckpt), "steps": 2}
    assert weights(again / "phantom_coordmap.onnx") == weights(first / "phantom_coordmap.onnx")
    fresh = tmp_path / "fresh"
    train_phantom(PhantomConfig(out=fresh, samples=4, coordmap_steps=0, networks=("coordmap",), threads=1, seed=7))
    assert weights(fresh / "phantom_coordmap.onnx") != weights(first / "phantom_coordmap.onnx")


def test_a_checkpoint_of_another_network_is_refused_naming_it(tmp_path):
    train_phantom(PhantomConfig(out=tmp_path / "loc", locator_samples=2, max_steps=1, networks=("locator",), threads=1))
    wrong = tmp_path / "loc" / "checkpoints" / "phantom_locator.pt"
    with pytest.raises(ValueError, match="phantom_locator.pt: a checkpoint of another network"):
        train_phantom(PhantomConfig(out=tmp_path / "x", samples=4, max_steps=1, networks=("coordmap",), threads=1,
                                    coordmap_init=wrong))
    with pytest.raises(ValueError, match="missing.pt: no such checkpoint"):
        train_phantom(PhantomConfig(out=tmp_path / "y", samples=4, max_steps=1, networks=("coordmap",), threads=1,
                                    coordmap_init=tmp_path / "missing.pt"))
