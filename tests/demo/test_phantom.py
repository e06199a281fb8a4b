"""`python -m incusreg.phantom`: a seeded run is reproducible (both networks' initial weights are
drawn from the seed, not from torch's per-process default seed)."""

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
