// The pipeline's trust decision (docs/reliability.md), as the pose JSON carries it: `trusted`
// beside the pose, and `trust` with the calibrated probability `p_right`, the model's
// `threshold` and the `reasons` a pose is not trusted. An untrusted pose is a start to correct,
// never a ground truth to accept unseen, so the page says so wherever it shows one.

// { state: "trusted" | "untrusted" | "unknown", p, threshold, reasons } of a pipeline estimate.
export function decision(e) {
  if (!e) return null;
  const t = e.trust && typeof e.trust === "object" ? e.trust : {};
  const reasons = Array.isArray(t.reasons) ? t.reasons.map(String) : [];
  const state = e.trusted === true ? "trusted" : e.trusted === false ? "untrusted" : "unknown";
  if (state === "unknown" && !reasons.length) reasons.push("this pipeline output carries no trust decision");
  const num = (x) => (typeof x === "number" && Number.isFinite(x) ? x : null);
  return { state, p: num(t.p_right), threshold: num(t.threshold), reasons };
}

const LABEL = { trusted: "trusted", untrusted: "not trusted", unknown: "no decision" };

// Fill `box` (a .trust element) with the decision of estimate `e`.
export function show(box, e) {
  box.replaceChildren();
  const d = decision(e);
  box.dataset.state = d ? d.state : "none";
  const head = document.createElement("div");
  head.className = "trust-head";
  const name = document.createElement("span");
  name.textContent = "Trust decision";
  const badge = document.createElement("span");
  badge.className = "trust-badge";
  badge.textContent = d ? LABEL[d.state] : "not run";
  head.append(name, badge);
  box.appendChild(head);
  if (!d) return;
  if (d.p !== null) {
    const p = document.createElement("div");
    p.className = "trust-p";
    const rel = d.threshold === null ? "" : d.p >= d.threshold ? " ≥ " : " < ";
    p.textContent = `P(right) ${d.p.toFixed(2)}` + (d.threshold === null ? "" : `${rel}threshold ${d.threshold.toFixed(2)}`);
    box.appendChild(p);
  }
  if (d.reasons.length) {
    const ul = document.createElement("ul");
    ul.className = "trust-reasons";
    for (const r of d.reasons) {
      const li = document.createElement("li");
      li.textContent = r;
      ul.appendChild(li);
    }
    box.appendChild(ul);
  }
}
