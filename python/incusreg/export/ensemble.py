"""An ensemble of networks trained alike (same contract: kind, input, normalisation, map, training
cases, prior) as one ONNX model whose output is the mean of theirs, so that the Rust pipeline runs it
like any other model.

    python -m incusreg.ensemble OUT.onnx MODEL.onnx MODEL.onnx [MODEL.onnx...] [--amodal AMODAL.onnx...]

Why: on a patient the networks never saw, two runs of the same recipe that differ only in their seed
can give a held-out pose 16° or 150° off (docs/results.md); the mean of a few such runs does not
depend on one run's luck. The members' frozen encoder weights are bit-identical, so identical
initializers are stored once (the file grows by one decoder per member, not one network) and ONNX
Runtime's common-subexpression elimination computes the shared encoder once.

With ``--amodal``, the visibility, μ and ν are the mean of the members' and a fourth channel, the
amodal silhouette, the mean of the amodal models' (``train --amodal``, layout ``mask,mu,nu,amodal``):
networks trained with the amodal target regress (μ, ν) worse on held-out cases than networks trained
without it, so the shipped model takes each output from the networks that predict it best
(docs/results.md, "The amodal silhouette"). The amodal decoders sit in an ``If`` on an optional
boolean input ``amodal`` (default true): a caller that will not compare renders with the silhouette
feeds false, and the fourth channel is zeros at the cost of the three-channel model
(docs/model_contract.md).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto, compose, helper, numpy_helper

# Metadata every member must share: a mean of networks with different contracts is meaningless.
SHARED_KEYS = (
    "incusreg.kind",
    "incusreg.input_size",
    "incusreg.normalize_mean",
    "incusreg.normalize_std",
    "incusreg.output_layout",
    "incusreg.crop_scale",
    "incusreg.coordmap_id",
    "incusreg.training_cases",
    "incusreg.prior_rotation",
    "incusreg.prior_spread_deg",
)


class EnsembleError(ValueError):
    pass


def _tensor_key(t) -> str:
    a = numpy_helper.to_array(t)
    h = hashlib.sha256(a.tobytes())
    h.update(str((a.dtype.str, a.shape)).encode())
    return h.hexdigest()


AMODAL_LAYOUT = "mask,mu,nu,amodal"
# The optional boolean input that switches the amodal decoders on (metadata incusreg.amodal_input).
AMODAL_INPUT = "amodal"


def _eliminate_common_subexpressions(graph) -> None:
    """Drop every node that repeats an earlier one (same op, attributes and inputs), renaming its
    outputs to the earlier node's. The members' frozen encoders are the same nodes on the same
    (deduplicated) weights, so this leaves one encoder. ONNX Runtime does the same when it loads
    the model, but not across the boundary of the ``If`` that holds the amodal decoders."""
    seen, rename, keep = {}, {}, []
    for n in graph.node:  # ONNX graphs are topologically sorted
        n.input[:] = [rename.get(x, x) for x in n.input]
        key = (n.domain, n.op_type, tuple(n.input), tuple(a.SerializeToString() for a in n.attribute))
        if key in seen and len(seen[key].output) == len(n.output):
            rename.update(zip(n.output, seen[key].output))
            continue
        seen[key] = n
        keep.append(n)
    del graph.node[:]
    graph.node.extend(keep)


def _upstream(nodes, name: str) -> set[int]:
    """Indices of the nodes that ``name`` depends on."""
    producer = {o: i for i, n in enumerate(nodes) for o in n.output}
    found, stack = set(), [name]
    while stack:
        i = producer.get(stack.pop())
        if i is not None and i not in found:
            found.add(i)
            stack.extend(nodes[i].input)
    return found


def _switch_amodal(nodes, initializers: dict, visible: str, plane: str, output: str):
    """``output`` = Concat(visible, If(amodal) {the nodes only ``plane`` needs} else {zeros}): the
    nodes and initializers of the main graph, with the amodal decoders (and the weights only they
    use, kept local so that ONNX Runtime optimises the branch like the main graph) in the branch."""
    needed = _upstream(nodes, visible)
    branch = [n for i, n in enumerate(nodes) if i in _upstream(nodes, plane) and i not in needed]
    main = [n for i, n in enumerate(nodes) if i in needed]
    outside = {x for n in main for x in n.input} | {visible}
    local = {x for n in branch for x in n.input} - outside
    branch_weights = [t for t in initializers.values() if t.name in local]
    for key in [k for k, t in initializers.items() if t.name in local]:
        del initializers[key]
    for name, v in (("zero_start", 0), ("zero_end", 1), ("zero_axis", 1)):
        initializers[name] = numpy_helper.from_array(np.array([v], np.int64), name)
    initializers["zero"] = numpy_helper.from_array(np.array(0, np.float32), "zero")
    initializers[AMODAL_INPUT] = numpy_helper.from_array(np.array(True), AMODAL_INPUT)
    with_plane = helper.make_graph(branch, "amodal_decoders", [],
                                   [helper.make_tensor_value_info(plane, TensorProto.FLOAT, None)], branch_weights)
    zeros = helper.make_graph(
        [helper.make_node("Slice", [visible, "zero_start", "zero_end", "zero_axis"], ["first_plane"]),
         helper.make_node("Mul", ["first_plane", "zero"], ["no_plane"])],
        "no_amodal_decoders", [], [helper.make_tensor_value_info("no_plane", TensorProto.FLOAT, None)])
    main.append(helper.make_node("If", [AMODAL_INPUT], ["amodal_or_zeros"], name="amodal_switch",
                                 then_branch=with_plane, else_branch=zeros))
    main.append(helper.make_node("Concat", [visible, "amodal_or_zeros"], [output], axis=1, name="with_amodal"))
    return main, helper.make_tensor_value_info(AMODAL_INPUT, TensorProto.BOOL, [])


def _load(p: Path):
    if not Path(p).is_file():
        raise EnsembleError(f"{p}: no such model")
    try:
        m = onnx.load(str(p))
    except Exception as e:  # noqa: BLE001 - protobuf raises several types
        raise EnsembleError(f"{p}: not an ONNX model ({e})") from None
    names = ([i.name for i in m.graph.input], [o.name for o in m.graph.output])
    if names != (["image"], ["output"]):
        raise EnsembleError(f"{p}: inputs {names[0]} / outputs {names[1]}, expected ['image'] / ['output']")
    return m


def _layout(md: dict) -> str:
    return md.get("incusreg.output_layout", "mask,mu,nu")


def ensemble_model(paths: list[Path], amodal: list[Path] | None = None):
    """The merged ``onnx.ModelProto`` of ``paths`` (at least two models in all): the mean of their
    outputs, or with ``amodal`` (models of layout ``mask,mu,nu,amodal``) the mean of the members'
    three channels and the mean of the amodal models' fourth."""
    amodal = list(amodal or [])
    if len(paths) + len(amodal) < 2 or not paths:
        raise EnsembleError("an ensemble needs at least two models")
    models = [_load(p) for p in paths]
    extra = [_load(p) for p in amodal]
    meta = [{q.key: q.value for q in m.metadata_props} for m in models]
    extra_meta = [{q.key: q.value for q in m.metadata_props} for m in extra]
    if amodal and _layout(meta[0]) != "mask,mu,nu":
        raise EnsembleError(f"{paths[0]}: output layout {_layout(meta[0])!r}; with --amodal the members must be "
                            "'mask,mu,nu'")
    for p, md in zip(amodal, extra_meta):
        if _layout(md) != AMODAL_LAYOUT:
            raise EnsembleError(f"{p}: output layout {_layout(md)!r}, expected {AMODAL_LAYOUT!r} (train --amodal)")
    # Every model shares the first one's contract; the amodal ones differ in their layout only.
    others = [(p, md, SHARED_KEYS) for p, md in zip(paths[1:], meta[1:])]
    others += [(p, md, [k for k in SHARED_KEYS if k != "incusreg.output_layout"]) for p, md in zip(amodal, extra_meta)]
    for p, md, keys in others:
        for k in keys:
            if md.get(k) != meta[0].get(k):
                raise EnsembleError(f"{p}: {k} is {md.get(k)!r} but {paths[0]} has {meta[0].get(k)!r}")
    everything = models + extra
    opsets = {(o.domain, o.version) for m in everything for o in m.opset_import}
    if len({d for d, _ in opsets}) != len(opsets):
        raise EnsembleError(f"{paths[0]}: the members use different opset versions {sorted(opsets)}")

    nodes, outputs = [], []
    initializers: dict[str, object] = {}  # content hash → the stored tensor
    for k, m in enumerate(everything):
        m = compose.add_prefix(m, f"m{k}_")
        rename = {f"m{k}_image": "image"}
        for t in m.graph.initializer:
            key = _tensor_key(t)
            old_name = t.name
            if key not in initializers:
                t.name = f"w{len(initializers)}"
                initializers[key] = t
            rename[old_name] = initializers[key].name
        for n in m.graph.node:
            n.input[:] = [rename.get(x, x) for x in n.input]
            nodes.append(n)
        outputs.append(f"m{k}_output")
    out_info = models[0].graph.output[0]
    if not extra:
        nodes.append(helper.make_node("Mean", outputs, ["output"], name="ensemble_mean"))
    else:
        # Mean of one input is the identity, so both halves may have a single model.
        nodes.append(helper.make_node("Mean", outputs[: len(models)], ["visible_mean"], name="ensemble_mean"))
        nodes.append(helper.make_node("Mean", outputs[len(models):], ["amodal_mean"], name="amodal_mean"))
        for name, v in (("amodal_start", 3), ("amodal_end", 4), ("amodal_axis", 1)):
            t = numpy_helper.from_array(np.array([v], np.int64), name)
            initializers[name] = t
        nodes.append(helper.make_node("Slice", ["amodal_mean", "amodal_start", "amodal_end", "amodal_axis"],
                                      ["amodal_plane"], name="amodal_plane"))
        out_info = extra[0].graph.output[0]
    g = helper.make_graph(nodes, "incusreg_ensemble", [models[0].graph.input[0]], [out_info],
                          list(initializers.values()))
    _eliminate_common_subexpressions(g)
    if extra:
        nodes, switch = _switch_amodal(list(g.node), initializers, "visible_mean", "amodal_plane", "output")
        g = helper.make_graph(nodes, "incusreg_ensemble", [models[0].graph.input[0], switch], [out_info],
                              list(initializers.values()))
    out = helper.make_model(g, opset_imports=list(models[0].opset_import), ir_version=models[0].ir_version)
    out.producer_name = "incusreg"
    # A member that is itself an ensemble brings its own counts: this ensemble's replace them.
    md = {k: v for k, v in meta[0].items() if k not in ("incusreg.ensemble_members", "incusreg.amodal_members")}
    md["incusreg.ensemble_members"] = str(len(models))
    # Networks trained for a patient's anatomy (train --patient) say so, whichever half they are in.
    patients = sorted({m["incusreg.patient_anatomy"] for m in meta + extra_meta if m.get("incusreg.patient_anatomy")})
    if patients:
        md["incusreg.patient_anatomy"] = ",".join(patients)
    if extra:
        md["incusreg.output_layout"] = AMODAL_LAYOUT
        md["incusreg.amodal_members"] = str(len(extra))
        md["incusreg.amodal_input"] = AMODAL_INPUT
    for key, value in md.items():
        q = out.metadata_props.add()
        q.key, q.value = key, value
    onnx.checker.check_model(out)
    return out


def parity(paths: list[Path], out: Path, n: int = 2, seed: int = 0, amodal: list[Path] | None = None) -> float:
    """Max |ensemble − mean of the members| on a random batch, through onnxruntime (with ``amodal``:
    the members' mean, then the amodal models' mean fourth channel)."""
    so = ort.SessionOptions()
    # ONNX Runtime warns that the switch, an input with a default, cannot be constant-folded: the point.
    so.log_severity_level = 3
    sess = ort.InferenceSession(str(out), so, providers=["CPUExecutionProvider"])
    dims = sess.get_inputs()[0].shape
    x = np.random.default_rng(seed).standard_normal([n] + [int(d) for d in dims[1:]]).astype(np.float32)

    def mean(ps):
        sessions = [ort.InferenceSession(str(p), providers=["CPUExecutionProvider"]) for p in ps]
        return np.mean([s.run(["output"], {"image": x})[0] for s in sessions], axis=0)

    ref = mean(paths)
    diff = 0.0
    if amodal:
        # Switched off, the amodal decoders leave a zero plane beside the same three channels.
        off = sess.run(["output"], {"image": x, AMODAL_INPUT: np.array(False)})[0]
        diff = float(np.abs(np.concatenate([ref, np.zeros_like(ref[:, :1])], axis=1) - off).max())
        ref = np.concatenate([ref, mean(amodal)[:, 3:4]], axis=1)
    got = sess.run(["output"], {"image": x})[0]
    return max(diff, float(np.abs(ref - got).max()))


def write_ensemble(paths: list[Path], out: Path, amodal: list[Path] | None = None) -> float:
    """Write the ensemble of ``paths`` (and ``amodal``) to ``out``; returns its parity with the
    members' mean."""
    amodal = [Path(p) for p in amodal or []]
    model = ensemble_model([Path(p) for p in paths], amodal)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save_model(model, str(out), save_as_external_data=False)
    return parity([Path(p) for p in paths], out, amodal=amodal)
