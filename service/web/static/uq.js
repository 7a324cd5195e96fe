// squeal service page: the uncertainty view (POST /v1/uq, followed until it ends; uses app.js's helpers).
"use strict";

const UQ_EXAMPLE = {
  preset: "paper",
  params: { nx: 30, nz: 20 },
  inputs: {
    mu: { dist: "uniform", low: 0.25, high: 0.35 },
    disc_damping_ratio: { dist: "uniform", low: 0.0, high: 0.01 },
  },
  quantity: "unstable",
};

let uqFollowing = 0; // a new submission stops following the previous one

function uqDistribution(d) {
  const args = Object.entries(d).filter(([k]) => k !== "dist").map(([k, v]) => `${k} ${fmt(v)}`);
  return `${d.dist} (${args.join(", ")})`;
}

function uqStatus(job) {
  const p = job.progress;
  $("#uq-status").textContent = `${job.status}: ${p.done} of ${p.total} model runs`
    + (job.error ? ` (${job.error})` : "");
}

async function submitUq(event) {
  event.preventDefault();
  const f = $("#uq-form");
  const body = () => {
    let spec;
    try {
      spec = JSON.parse(f.spec.value);
    } catch (err) {
      throw new FormError(["spec"], `not a JSON object: ${err.message}`);
    }
    return { spec, method: f.method.value, samples: token(f.samples.value), seed: integerToken(f.seed.value) };
  };
  $("#uq-result").hidden = true;
  await runForm(f, $("#uq-submit"), "/v1/uq", body, (job) => followUq(job));
}

async function followUq(job) {
  const mine = ++uqFollowing;
  renderUqInputs(job.spec);
  uqStatus(job);
  while (!TERMINAL.has(job.status)) {
    await new Promise((resolve) => setTimeout(resolve, 500));
    if (mine !== uqFollowing) return;
    try {
      job = await apiJson(`/v1/uq/${encodeURIComponent(job.id)}`);
    } catch (err) {
      notice(`Could not follow the uncertainty job: ${err.message}`);
      return;
    }
    uqStatus(job);
  }
  if (job.status === "succeeded") renderUqResult(await apiJson(`/v1/uq/${encodeURIComponent(job.id)}/result`));
}

function renderUqInputs(spec) {
  const rows = Object.entries(spec.inputs || {}).map(([name, d]) => el("tr", {},
    el("td", { text: name }), el("td", { text: uqDistribution(d) })));
  const field = spec.field || {};
  if (field.sigma_mpa > 0) {
    rows.push(el("tr", {}, el("td", { text: "field" }),
      el("td", { text: `random, sigma ${fmt(field.sigma_mpa)} MPa` })));
  }
  $("#uq-inputs tbody").replaceChildren(...rows);
}

function renderUqResult(r) {
  $("#uq-result").hidden = false;
  const [low, high] = r.interval;
  $("#uq-probability").textContent = `${fmt(r.probability)} (95 % interval ${fmt(low)} to ${fmt(high)})`;
  $("#uq-facts").replaceChildren(
    el("dt", { text: "method" }), el("dd", { text: r.method }),
    el("dt", { text: "quantity" }), el("dd", { text: r.quantity }),
    el("dt", { text: "model runs" }), el("dd", { text: String(r.model_evaluations) }));
  const sobol = r.first && r.total;
  $("#uq-sobol").hidden = !sobol;
  if (!sobol) return;
  const names = Object.keys(r.first);
  const bars = (which, label) => ({
    type: "bar",
    name: label,
    x: names,
    y: names.map((n) => which[n].value),
    error_y: {
      type: "data",
      symmetric: false,
      array: names.map((n) => which[n].high - which[n].value),
      arrayminus: names.map((n) => which[n].value - which[n].low),
    },
  });
  plot("uq-sobol-plot", [bars(r.first, "first order"), bars(r.total, "total")], {
    barmode: "group",
    margin: { t: 20, r: 10, b: 60, l: 60 },
    yaxis: { title: { text: "Sobol' index (95 % interval)" } },
    legend: { orientation: "h", y: -0.25 },
  });
}

document.addEventListener("DOMContentLoaded", () => {
  const f = $("#uq-form");
  f.spec.value = JSON.stringify(UQ_EXAMPLE, null, 2);
  f.addEventListener("submit", submitUq);
});
