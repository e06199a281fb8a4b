"""ONNX export of both networks (opset 18, one self-contained file) with the model contract's
metadata (docs/model_contract.md), and a PyTorch ↔ onnxruntime parity check.

    python -m incusreg.export CHECKPOINT.pt OUT.onnx
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

OPSET = 18


def _fmt(v) -> str:
    return ",".join(f"{float(x):.6g}" for x in v)


def contract_metadata(kind: str, input_wh, mean, std, training_cases, crop_scale=None, coordmap_id=None, extra=None,
                      amodal: bool = False) -> dict[str, str]:
    import incusreg

    md = {
        "incusreg.kind": kind,
        "incusreg.input_size": f"{int(input_wh[0])},{int(input_wh[1])}",
        "incusreg.normalize_mean": _fmt(mean),
        "incusreg.normalize_std": _fmt(std),
        "incusreg.training_cases": ",".join(training_cases),
        "incusreg.version": incusreg.__version__,
        "incusreg.output_layout": ("mask,mu,nu,amodal" if amodal else "mask,mu,nu") if kind == "coordmap" else "mask",
    }
    if kind == "coordmap":
        if crop_scale is None or coordmap_id is None:
            raise ValueError("a coordmap model needs crop_scale and coordmap_id metadata")
        md["incusreg.crop_scale"] = f"{float(crop_scale):.6g}"
        md["incusreg.coordmap_id"] = coordmap_id
    for k, v in (extra or {}).items():
        md[f"incusreg.{k}"] = str(v)
    return md


def prior_metadata(cases) -> dict[str, str]:
    """The viewing prior of the training cases (``incusreg.prior_rotation``, row-major, right-ear
    convention, and ``incusreg.prior_spread_deg``): it ships with the model, so a model never
    carries the prior of a case it was not trained on (docs/model_contract.md)."""
    import incusreg

    sides = []
    for c in cases:
        side = incusreg.mesh_side(c.V, c.F)
        if side is None:
            raise ValueError(f"case {c.name}: the ossicles mesh encloses no volume; cannot tell its side")
        sides.append(side)
    mean, spread = incusreg.viewing_prior([np.asarray(c.R, dtype=np.float64) for c in cases], sides)
    return {
        "incusreg.prior_rotation": ",".join(f"{x:.12g}" for x in np.asarray(mean).ravel()),
        "incusreg.prior_spread_deg": f"{spread:.6g}",
    }


def export_onnx(net: torch.nn.Module, path: Path, input_wh, metadata: dict[str, str], check: bool = True) -> float | None:
    """Export ``net`` (eval mode, CPU, fp32) with a dynamic batch axis; write ``metadata`` into
    metadata_props; return the max |PyTorch − onnxruntime| on a random batch when ``check``."""
    import onnx

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    net = net.to("cpu").float().eval()
    W, H = int(input_wh[0]), int(input_wh[1])
    x = torch.randn(2, 3, H, W, generator=torch.Generator().manual_seed(0))
    tmp = path.with_suffix(".tmp.onnx")
    with torch.no_grad():
        torch.onnx.export(
            net, (x,), str(tmp), input_names=["image"], output_names=["output"], opset_version=OPSET,
            dynamic_axes={"image": {0: "N"}, "output": {0: "N"}}, dynamo=False,
        )
    model = onnx.load(str(tmp), load_external_data=True)
    tmp.unlink()
    del model.metadata_props[:]
    for k, v in metadata.items():
        p = model.metadata_props.add()
        p.key, p.value = k, v
    model.producer_name = "incusreg"
    onnx.checker.check_model(model)
    onnx.save_model(model, str(path), save_as_external_data=False)
    if not check:
        return None
    return parity(net, path, x)


def parity(net: torch.nn.Module, path: Path, x: torch.Tensor) -> float:
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    with torch.no_grad():
        ref = net(x).numpy()
    got = sess.run(["output"], {"image": x.numpy()})[0]
    return float(np.abs(ref - got).max())


def read_metadata(path: Path) -> dict[str, str]:
    import onnx

    m = onnx.load(str(path), load_external_data=False)
    return {p.key: p.value for p in m.metadata_props}


def net_from_checkpoint(path: Path):
    from incusreg.nets import NetConfig, build_net

    ck = torch.load(str(path), map_location="cpu", weights_only=False)
    meta = ck["meta"]
    net = build_net(NetConfig(**meta["net"]), pretrained=False)
    net.load_state_dict(ck["state_dict"])
    return net.eval(), meta


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m incusreg.export", description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--prior-cases", nargs="+", type=Path, default=None,
                    help="case folders to (re)compute the viewing prior from: exactly the checkpoint's training cases")
    a = ap.parse_args(argv)
    if not a.checkpoint.is_file():
        print(f"incusreg.export: error: {a.checkpoint}: no such checkpoint", file=sys.stderr)
        return 2
    net, meta = net_from_checkpoint(a.checkpoint)
    md = dict(meta["onnx_metadata"])
    if a.prior_cases:
        from incusreg.cases import CaseError, load_case

        try:
            cases = [load_case(d, with_occluders=False) for d in a.prior_cases]
        except CaseError as e:
            print(f"incusreg.export: error: {e}", file=sys.stderr)
            return 2
        trained = sorted(x for x in md.get("incusreg.training_cases", "").split(",") if x)
        if sorted(c.name for c in cases) != trained:
            print(f"incusreg.export: error: --prior-cases {', '.join(c.name for c in cases)} are not the checkpoint's "
                  f"training cases ({', '.join(trained)}): a prior from other cases would leak their poses", file=sys.stderr)
            return 2
        md.update(prior_metadata(cases))
    diff = export_onnx(net, a.out, meta["input_wh"], md)
    print(f"{a.out}: exported, max |torch - onnxruntime| = {diff:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
