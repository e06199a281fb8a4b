"""The model contract's metadata (docs/model_contract.md) that an exported network carries: kind,
input size, normalisation, training cases, output layout, the crop scale and map identity of a
coordinate-map model, and the viewing prior of its training cases."""

from __future__ import annotations

import numpy as np

from incusreg._incusreg import __version__, mesh_side, viewing_prior


def _fmt(v) -> str:
    return ",".join(f"{float(x):.6g}" for x in v)


def contract_metadata(kind: str, input_wh, mean, std, training_cases, crop_scale=None, coordmap_id=None, extra=None,
                      amodal: bool = False) -> dict[str, str]:
    md = {
        "incusreg.kind": kind,
        "incusreg.input_size": f"{int(input_wh[0])},{int(input_wh[1])}",
        "incusreg.normalize_mean": _fmt(mean),
        "incusreg.normalize_std": _fmt(std),
        "incusreg.training_cases": ",".join(training_cases),
        "incusreg.version": __version__,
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
    sides = []
    for c in cases:
        side = mesh_side(c.V, c.F)
        if side is None:
            raise ValueError(f"case {c.name}: the ossicles mesh encloses no volume; cannot tell its side")
        sides.append(side)
    mean, spread = viewing_prior([np.asarray(c.R, dtype=np.float64) for c in cases], sides)
    return {
        "incusreg.prior_rotation": ",".join(f"{x:.12g}" for x in np.asarray(mean).ravel()),
        "incusreg.prior_spread_deg": f"{spread:.6g}",
    }
