// The judge's page: draw the trajectory, replay it, take a score, talk to /api/*.
// Plain JS, no build step. Identity is the session cookie; every POST carries the
// CSRF token; every submission carries a client_submission_id, reused on retries.
(function () {
  "use strict";
  const boot = JSON.parse(document.getElementById("boot").textContent);
  const scale = boot.scale;
  const cell = boot.cell;
  const $ = (id) => document.getElementById(id);
  const svg = $("overlay");
  const NS = "http://www.w3.org/2000/svg";
  let task = null, value = null, anim = null, playing = false, busy = false;

  function newId() {
    const a = new Uint8Array(16);
    crypto.getRandomValues(a);
    return Array.from(a, (b) => b.toString(16).padStart(2, "0")).join("");
  }

  function status(msg, isError) {
    const s = $("status");
    s.textContent = msg || "";
    s.className = "status" + (isError ? " error" : "");
  }

  async function post(path, body, tries) {
    // retry network failures with the same body (and so the same client_submission_id)
    tries = tries || 3;
    for (let i = 0; i < tries; i++) {
      try {
        const r = await fetch(path, {
          method: "POST", credentials: "same-origin",
          headers: {"Content-Type": "application/json", "X-CSRF-Token": boot.csrf},
          body: JSON.stringify(body || {}),
        });
        let data = null;
        try { data = await r.json(); } catch (e) { data = {ok: false, error: "bad reply"}; }
        return {status: r.status, data: data};
      } catch (e) {
        if (i === tries - 1) return {status: 0, data: {ok: false, error: "network error: " + e}};
        await new Promise((res) => setTimeout(res, 500 * (i + 1)));
      }
    }
  }

  // ------------------------------------------------------------------ drawing
  function el(name, attrs) {
    const e = document.createElementNS(NS, name);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    return e;
  }
  function centre(rc) { return [(rc[1] + 0.5) * cell, (rc[0] + 0.5) * cell]; }

  function draw(cells) {
    while (svg.firstChild) svg.removeChild(svg.firstChild);
    const pts = cells.map(centre);
    svg.appendChild(el("polyline", {points: pts.map((p) => p.join(",")).join(" "),
      fill: "none", stroke: "#ffffff", "stroke-width": 6, "stroke-opacity": 0.7,
      "stroke-linejoin": "round"}));
    svg.appendChild(el("polyline", {id: "path", points: pts.map((p) => p.join(",")).join(" "),
      fill: "none", stroke: "#1f4fd6", "stroke-width": 3, "stroke-linejoin": "round"}));
    // direction arrows on every 4th move
    let n = 0;
    for (let i = 1; i < pts.length; i++) {
      const [x0, y0] = pts[i - 1], [x1, y1] = pts[i];
      if (x0 === x1 && y0 === y1) continue;
      if (n++ % 4 !== 0) continue;
      const ang = Math.atan2(y1 - y0, x1 - x0) * 180 / Math.PI;
      const mx = (x0 + x1) / 2, my = (y0 + y1) / 2;
      svg.appendChild(el("path", {d: "M -7 -6 L 7 0 L -7 6 Z", fill: "#ffd400", stroke: "#000",
        "stroke-width": 1, transform: `translate(${mx},${my}) rotate(${ang})`, class: "arrow"}));
    }
    const [sx, sy] = pts[0], [ex, ey] = pts[pts.length - 1];
    svg.appendChild(el("circle", {id: "start", cx: sx, cy: sy, r: 9, fill: "#19c23a",
      stroke: "#000", "stroke-width": 2}));
    svg.appendChild(el("rect", {id: "end", x: ex - 8, y: ey - 8, width: 16, height: 16,
      fill: "#e02020", stroke: "#000", "stroke-width": 2}));
    svg.appendChild(el("circle", {id: "walker", cx: sx, cy: sy, r: 7, fill: "#fff",
      stroke: "#1f4fd6", "stroke-width": 3}));
  }

  // ------------------------------------------------------------------- replay
  function replay() {
    if (!task) return;
    stop();
    const pts = task.cells.map(centre);
    const walker = $("walker");
    const t0 = performance.now();
    playing = true;
    $("play").textContent = "Pause";
    let elapsed = 0, last = t0;
    function frame(now) {
      if (!playing) { last = now; anim = requestAnimationFrame(frame); return; }
      elapsed += (now - last) * parseFloat($("speed").value);
      last = now;
      const pos = elapsed / 1000 * 6;  // 6 steps per second at 1x
      const i = Math.min(Math.floor(pos), pts.length - 1);
      const f = Math.min(pos - i, 1);
      const a = pts[i], b = pts[Math.min(i + 1, pts.length - 1)];
      walker.setAttribute("cx", a[0] + (b[0] - a[0]) * f);
      walker.setAttribute("cy", a[1] + (b[1] - a[1]) * f);
      if (i >= pts.length - 1) { anim = null; playing = false; $("play").textContent = "Play"; return; }
      anim = requestAnimationFrame(frame);
    }
    anim = requestAnimationFrame(frame);
  }
  function stop() { if (anim) cancelAnimationFrame(anim); anim = null; playing = false; }
  function togglePlay() {
    if (anim) { playing = !playing; $("play").textContent = playing ? "Pause" : "Play"; }
    else replay();
  }

  // -------------------------------------------------------------------- scale
  const values = (function () {
    if (scale.kind === "points") return scale.points.map((p) => p[0]);
    const out = [], n = Math.round((scale.hi - scale.lo) / scale.step);
    for (let i = 0; i <= n; i++) out.push(+(scale.lo + i * scale.step).toFixed(10));
    return out;
  })();

  function setValue(v) {
    value = v;
    if (scale.kind === "points") {
      document.querySelectorAll('input[name="score"]').forEach((r) => {
        r.checked = (parseFloat(r.value) === v);
      });
    } else {
      $("score-range").value = v;
      $("score-value").textContent = String(v);
    }
  }
  function nearestIndex(v) {
    let best = 0;
    values.forEach((x, i) => { if (Math.abs(x - v) < Math.abs(values[best] - v)) best = i; });
    return best;
  }
  function stepBy(d) {
    if (value === null) { setValue(values[d > 0 ? 0 : values.length - 1]); return; }
    const i = Math.max(0, Math.min(values.length - 1, nearestIndex(value) + d));
    setValue(values[i]);
  }
  function digit(d) {
    if (scale.kind === "points") {
      if (d >= 1 && d <= values.length) setValue(values[d - 1]);
      return;
    }
    // a digit sets that value when it is on the scale, else that tenth of the range
    if (d >= scale.lo && d <= scale.hi) setValue(values[nearestIndex(d)]);
    else setValue(values[nearestIndex(scale.lo + (scale.hi - scale.lo) * d / 9)]);
  }

  // --------------------------------------------------------------- the flow
  function show(section) {
    for (const id of ["consent", "task", "finished"]) $(id).hidden = (id !== section);
  }
  function progress(p) {
    if (p) $("progress").textContent = `${Math.min(p.done + (task ? 1 : 0), p.total)} of ${p.total}`;
  }

  async function next() {
    const r = await post("/api/next", {});
    if (r.status !== 200) { status(r.data.error || "could not load the next trajectory", true); return; }
    const d = r.data;
    if (d.state !== "task") {
      task = null; stop();
      show("finished");
      $("finished-message").textContent = d.message;
      $("progress").textContent = `${d.progress.done} of ${d.progress.total}`;
      if (d.completion_code) {
        $("completion-code").textContent = d.completion_code;
        $("completion").hidden = false;
      }
      return;
    }
    task = d.task;
    value = null;
    if (scale.kind === "points") document.querySelectorAll('input[name="score"]').forEach((x) => { x.checked = false; });
    else $("score-value").textContent = "not set";
    show("task");
    progress(d.progress);
    draw(task.cells);
    replay();
  }

  async function submit() {
    if (!task || busy) return;
    if (value === null) { status("Set a score first (digits, arrows or the mouse).", true); return; }
    busy = true;
    const body = {trajectory_id: task.trajectory_id, value: value, client_submission_id: newId()};
    const r = await post("/api/score", body);
    busy = false;
    if (r.status === 200) { status(`Saved ${value} for this trajectory.`); await next(); }
    else if (r.status === 410 || r.status === 409) { status(r.data.error, true); await next(); }
    else status(r.data.error || `error ${r.status}`, true);
  }

  async function cantJudge() {
    if (!task || busy) return;
    busy = true;
    const r = await post("/api/cant-judge", {trajectory_id: task.trajectory_id, client_submission_id: newId()});
    busy = false;
    if (r.status === 200) { status("Recorded: can't judge this one."); await next(); }
    else if (r.status === 410 || r.status === 409) { status(r.data.error, true); await next(); }
    else status(r.data.error || `error ${r.status}`, true);
  }

  async function undo() {
    if (busy) return;
    busy = true;
    const r = await post("/api/undo", {client_submission_id: newId()});
    busy = false;
    if (r.status === 200) { status("Undone: your last answer was withdrawn."); await next(); }
    else status(r.data.error || `error ${r.status}`, true);
  }

  // ----------------------------------------------------------------- wiring
  $("submit").addEventListener("click", submit);
  $("cant").addEventListener("click", cantJudge);
  $("undo").addEventListener("click", undo);
  $("replay").addEventListener("click", replay);
  $("play").addEventListener("click", togglePlay);
  if (scale.kind === "points") {
    document.querySelectorAll('input[name="score"]').forEach((r) =>
      r.addEventListener("change", () => setValue(parseFloat(r.value))));
  } else {
    $("score-range").addEventListener("input", (e) => setValue(parseFloat(e.target.value)));
  }
  document.addEventListener("keydown", (e) => {
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    if ($("task").hidden) return;
    const k = e.key;
    if (/^[0-9]$/.test(k)) { digit(parseInt(k, 10)); e.preventDefault(); }
    else if (k === "ArrowRight" || k === "ArrowUp") { stepBy(1); e.preventDefault(); }
    else if (k === "ArrowLeft" || k === "ArrowDown") { stepBy(-1); e.preventDefault(); }
    else if (k === "Enter") { submit(); e.preventDefault(); }
    else if (k === "r" || k === "R") { replay(); e.preventDefault(); }
    else if (k === "s" || k === "S") { cantJudge(); e.preventDefault(); }
    else if (k === "u" || k === "U") { undo(); e.preventDefault(); }
    else if (k === " ") { togglePlay(); e.preventDefault(); }
  });
  $("consent-agree").addEventListener("click", async () => {
    const r = await post("/api/consent", {agree: true});
    if (r.status === 200) next(); else status(r.data.error, true);
  });

  if (boot.consent_required) show("consent"); else next();
})();
