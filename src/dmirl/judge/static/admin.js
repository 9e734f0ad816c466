// The admin results page: poll the latest fit, switch calibration, invite judges.
(function () {
  "use strict";
  const boot = JSON.parse(document.getElementById("boot").textContent);
  const $ = (id) => document.getElementById(id);
  const root = boot.root || "";
  let shownFit = -1;

  // predicted against given scores: one dot per score, the diagonal for an exact fit
  function plotPredicted(given, predicted) {
    const svg = $("pred-plot");
    if (!svg) return;
    const NS = "http://www.w3.org/2000/svg";
    while (svg.firstChild) svg.removeChild(svg.firstChild);
    const W = 320, H = 240, m = 28;
    const all = given.concat(predicted);
    if (!all.length) return;
    let lo = Math.min(...all), hi = Math.max(...all);
    if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
    const x = (v) => m + (W - 2 * m) * (v - lo) / (hi - lo);
    const y = (v) => H - m - (H - 2 * m) * (v - lo) / (hi - lo);
    const add = (name, attrs, text) => {
      const e = document.createElementNS(NS, name);
      for (const k in attrs) e.setAttribute(k, attrs[k]);
      if (text !== undefined) e.textContent = text;
      svg.appendChild(e);
      return e;
    };
    add("rect", {x: m, y: m, width: W - 2 * m, height: H - 2 * m, fill: "#fff", stroke: "#999"});
    add("line", {x1: x(lo), y1: y(lo), x2: x(hi), y2: y(hi), stroke: "#bbb"});
    given.forEach((g, i) => add("circle", {cx: x(g), cy: y(predicted[i]), r: 3, fill: "#1f4fd6",
                                             "fill-opacity": 0.6, class: "pred-dot"}));
    add("text", {x: m, y: H - 8, "font-size": 11}, fmt(lo));
    add("text", {x: W - m, y: H - 8, "font-size": 11, "text-anchor": "end"}, fmt(hi) + " given");
    add("text", {x: 4, y: m - 8, "font-size": 11}, "predicted " + fmt(hi));
  }

  function fmt(x, d) {
    if (x === null || x === undefined) return "–";
    // floating-point dust (1.84e-16) is 0 and trailing zeros go ("0.7", not "0.700"),
    // as in dmirl.ratings.agreement.format_stat
    if (typeof x === "number") return Number.isInteger(x) ? String(x) : (Math.abs(x) < 1e-12 ? "0" : String(Number(Number(x).toPrecision(d || 3))));
    return String(x);
  }
  function withCi(x, ci) {
    if (x === null || x === undefined) return "–";
    return ci && ci[0] !== null && ci[1] !== null ? `${fmt(x)} [${fmt(ci[0])}, ${fmt(ci[1])}]` : fmt(x);
  }
  function dl(node, pairs) {
    while (node.firstChild) node.removeChild(node.firstChild);
    for (const [k, v] of pairs) {
      const dt = document.createElement("dt"); dt.textContent = k;
      const dd = document.createElement("dd"); dd.textContent = v;
      node.appendChild(dt); node.appendChild(dd);
    }
  }
  async function post(path, body) {
    const r = await fetch(root + path, {method: "POST", credentials: "same-origin",
      headers: {"Content-Type": "application/json", "X-CSRF-Token": boot.csrf},
      body: JSON.stringify(body)});
    return {status: r.status, data: await r.json()};
  }

  function render(res, judges) {
    $("fit-info").textContent = res.fit_no ? `fit #${res.fit_no} on ${res.n_scores} scores (${res.calibration})` : "no fit yet";
    if (res.fit_no && res.fit_no !== shownFit) {
      shownFit = res.fit_no;
      $("reward-map").src = `${root}/admin/reward.png?fit=${res.fit_no}`;
      $("reward-map").dataset.fit = String(res.fit_no);
    }
    $("fit-detail").textContent = res.fitted_at ? `Fit #${res.fit_no}, ${new Date(res.fitted_at * 1000).toLocaleTimeString()}, ${fmt(res.seconds)} s.` : "";
    const pairs = [["fit", res.fit_no ? `#${res.fit_no} (${fmt(res.status)})` : "–"],
                   ["scores used", fmt(res.n_scores)],
                   ["trajectories scored", fmt(res.n_trajectories_scored)], ["method", fmt(res.method)]];
    if (res.f !== undefined && res.f !== null) pairs.push(["f (learned policy)", fmt(res.f)], ["floor (random policy)", fmt(res.floor)], ["roof (best linear reward)", fmt(res.roof)]);
    if (res.weights) pairs.push(["weights w_hat", res.weights.map((x) => fmt(x)).join(", ")]);
    if (res.residual_inf !== undefined && res.residual_inf !== null) pairs.push(["fit residual ||Mw - v||_inf", fmt(res.residual_inf)]);
    if (res.rank !== undefined && res.rank !== null) pairs.push(["rank of M", fmt(res.rank)]);
    dl($("fit-numbers"), pairs);
    plotPredicted(res.given || [], res.predicted || []);
    $("bound-report").textContent = res.bounds_text || "";
    $("fit-note").textContent = [res.message, res.calibration_note, ...(res.warnings || []),
      (res.skipped && res.skipped.length ? "skipped for time: " + res.skipped.join(", ") : ""),
      res.note, res.error].filter(Boolean).join(" · ");
    const ag = res.agreement || {};
    const a = [];
    const pct = `${Math.round(100 * (ag.confidence || 0.95))}%`;
    const m = ag.icc_reml || {};
    if (typeof m.icc_a1 === "number") {
      a.push([`ICC(A,1): one judge, absolute agreement (${pct} interval)`, withCi(m.icc_a1, m.icc_a1_ci)],
             ["ICC(C,1): one judge, consistency", withCi(m.icc_c1, m.icc_c1_ci)],
             [`ICC(A,k): the mean of k = ${fmt(m.k)} judges`, withCi(m.icc_ak, m.icc_ak_ci)],
             ["ICC model", `REML on all ${m.n_scores} scores (${m.n_items} items, ${m.n_judges} judges); variances item ${fmt(m.s2_item)}, judge ${fmt(m.s2_judge)}, residual ${fmt(m.s2_resid)}`]);
    }
    if ("alpha" in ag) a.push([`Krippendorff's alpha, interval (${pct} bootstrap)`, withCi(ag.alpha, ag.alpha_ci)]);
    if (ag.alpha_ordinal !== undefined && ag.alpha_ordinal !== null) a.push(["Krippendorff's alpha, ordinal", withCi(ag.alpha_ordinal, ag.alpha_ordinal_ci)]);
    if (ag.n_pairable_items !== undefined) a.push(["items with 2+ scores", fmt(ag.n_pairable_items)]);
    if (ag.icc && ag.icc.judges) a.push(["largest fully crossed block", `${ag.icc.judges.length} judges x ${ag.icc.items.length} items: ICC(2,1) ${fmt(ag.icc.icc2_1)}, ICC(3,1) ${fmt(ag.icc.icc3_1)}`]);
    dl($("agreement"), a);
    $("agreement-note").textContent = [ag.icc_reml_note, ag.alpha_note, ag.icc_note, ...(ag.warnings || []), ag.note].filter(Boolean).join(" · ");
    const tb = $("judges").tBodies[0];
    while (tb.firstChild) tb.removeChild(tb.firstChild);
    for (const j of judges) {
      const tr = document.createElement("tr");
      for (const [v, cls] of [[j.judge], [j.name, "name"], [j.n_scores], [j.n_gold], [j.n_cant_judge],
                               [fmt(j.bias)], [fmt(j.scale)], [j.consent === null ? "not asked" : (j.consent ? "yes" : "no")]]) {
        const td = document.createElement("td");
        td.textContent = String(v);
        if (cls) td.className = cls;
        tr.appendChild(td);
      }
      tb.appendChild(tr);
    }
  }

  async function poll() {
    try {
      const r = await fetch(root + "/admin/api/results", {credentials: "same-origin"});
      if (r.ok) { const d = await r.json(); render(d.results, d.judges); }
    } catch (e) { /* server restarting: try again */ }
    setTimeout(poll, 1500);
  }

  document.querySelectorAll('input[name="calibration"]').forEach((r) =>
    r.addEventListener("change", () => post("/admin/api/calibration", {mode: r.value})));
  async function invite() {
    const r = await post("/admin/api/judges", {name: $("invite-name").value});
    $("invite-link").textContent = r.status === 200 ? `${r.data.name}: ${r.data.link}` : r.data.error;
  }
  $("invite").addEventListener("click", invite);
  // the CSP forbids inline handlers: stop the forms' own submission (Enter in the name) here
  $("invite-form").addEventListener("submit", (e) => { e.preventDefault(); invite(); });
  $("calibration-form").addEventListener("submit", (e) => e.preventDefault());
  // open / pause / close the study, and log out
  for (const state of ["open", "paused", "closed"]) {
    $(`state-${state}`).addEventListener("click", async () => {
      const r = await post("/admin/api/state", {state: state});
      if (r.status === 200) $("study-state").textContent = r.data.state;
    });
  }
  $("logout").addEventListener("click", async () => {
    const r = await post("/logout", {});
    if (r.status === 200) window.location.replace(root + "/");
  });
  poll();
})();
