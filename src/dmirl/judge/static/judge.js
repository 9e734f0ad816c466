// The judge's page: draw the walk over the image, replay it, take a score, talk to /api/*.
// Plain JS, no build step. The page's CSP forbids inline script and style: everything is
// wired here, and the sizes set from here go through the CSSOM (which the CSP allows).
// Identity is the session cookie; every POST carries the CSRF token; every answer carries
// a client_submission_id, reused when the same answer is sent again after a lost connection.
(function () {
  "use strict";
  const $ = (id) => document.getElementById(id);
  const boot = JSON.parse($("boot").textContent);
  const root = boot.root || "";   // the app's root path: every URL starts with it
  const scale = boot.scale;
  const cell = boot.cell;
  const W = boot.width * cell, H = boot.height * cell;
  const svg = $("overlay");
  const NS = "http://www.w3.org/2000/svg";

  const STEPS_PER_SECOND = 6;           // replay speed at 1x
  const LEASE_WARNING = 60;             // s: the claim's countdown is shown in its last minute
  const RETRY_DELAYS = [1, 2, 4, 8, 16]; // s to wait before each new try after a lost connection
  const RETRY_STATUS = new Set([502, 503, 504]);  // a proxy's answer while the app restarts
  const MIN_CELL_PX = 12;               // zoom in by default when a step is smaller on screen
  const WALK_PX = 300;                  // zoomed in, the walk spans about this many pixels
  const MAX_ZOOM = 2;                   // ... at most this many screen pixels per image pixel

  let task = null;          // the task on screen (/api/next's "task")
  let pts = [];             // the walk's cell centres in image pixels
  let value = null;         // the chosen score, null while none is chosen
  let busy = false;         // a request is on its way: no second answer meanwhile
  let leaseDeadline = null; // performance.now() at which the claim on the task ends
  let undoUntil = null;     // performance.now() until which Undo works; null when unknown
  let lastAnswer = null;    // {kind, value, task_id} of the last answer sent from here
  let practice = false;     // the task on screen is a practice walk
  let feedback = false;     // a practice answer's feedback is on screen
  let cantLeft = null;      // "can't judge" answers left in the share (null: unknown)
  let pollTimer = null;     // asks again for a task when the pool was empty
  let zoomChoice = null;    // the judge's own zoom choice (true / false); null: automatic
  let view = {x: 0, y: 0, w: W, h: H};
  let zoomedTask = null;    // the task the view was last fitted to

  svg.style.setProperty("--ar", String(W / H));

  // an episode study: the task is an episode played on a canvas (player.js), not a walk
  const episodes = boot.kind === "episodes", NOUN = boot.noun || "walk";
  const player = episodes ? window.DmirlPlayer({
    canvas: $("player"), fps: boot.episode.fps, scrubber: $("scrub"), onState: playerState,
  }) : null;
  if (episodes) {
    $("player").style.setProperty("--ar", String(boot.episode.frame_width / boot.episode.frame_height));
  }
  function playerState(p) {
    const n = p.frames.length;
    $("frame-no").textContent = p.loading ? "loading..." : `step ${p.index} of ${Math.max(n - 1, 0)}`;
    $("play").textContent = p.playing ? "Pause" : "Play";
    $("player").dataset.playing = String(p.playing);
  }
  async function loadEpisode(t) {
    try {
      if (await player.load(`${root}/frames/${encodeURIComponent(t.task_id)}`) && task === t) player.play();
    } catch (e) {
      status("The episode could not be loaded. Reload the page to try again.", "error");
    }
  }

  // ----------------------------------------------------------------- messages
  function status(msg, kind) {
    const s = $("task").hidden ? $("page-status") : $("status");
    s.textContent = msg || "";
    s.className = "status" + (kind ? " " + kind : "");
  }
  function fmt(v) {
    if (scale.kind === "points") {
      const p = scale.points.find((q) => q[0] === v);
      return p ? `${v} (${p[1]})` : String(v);
    }
    return String(v);
  }
  // the server's refusals name the field first ("undo: too late; ..."): say it as a sentence
  function plain(r) {
    if (r.status === 401) return "Your session has ended. Open your invitation link again to go on.";
    if (r.status === 403 && /CSRF/i.test(r.data.error || "")) return "This page is out of date. Reload it to go on.";
    if (r.status >= 500) return `The server had a problem (error ${r.status}). Wait a moment, then try again.`;
    const e = String(r.data.error || `The request was refused (error ${r.status}).`)
      .replace(/^[a-z_]+: /, "");
    return e.charAt(0).toUpperCase() + e.slice(1) + (/[.!?]$/.test(e) ? "" : ".");
  }

  // ------------------------------------------------------------------ network
  const sleep = (ms) => new Promise((res) => setTimeout(res, ms));

  // POST a JSON body; a lost connection is tried again with the same body after 1, 2, 4, 8
  // and 16 s, saying so on the page. Returns {status, data}; status 0 when every try failed.
  async function post(path, body) {
    const text = JSON.stringify(body || {});
    for (let attempt = 0; ; attempt++) {
      let r = null, data = null;
      try {
        r = await fetch(root + path, {
          method: "POST", credentials: "same-origin",
          headers: {"Content-Type": "application/json", "X-CSRF-Token": boot.csrf},
          body: text,
        });
        try { data = await r.json(); } catch (e) { data = null; }
      } catch (e) {
        r = null;
      }
      // an unreadable 200 may hide a stored answer: sending it again is safe (same id)
      if (r !== null && !RETRY_STATUS.has(r.status) && !(r.status === 200 && data === null)) {
        if (attempt > 0) status("Connected again.", "ok");
        return {status: r.status, data: data && typeof data === "object" ? data : {ok: false}};
      }
      if (attempt >= RETRY_DELAYS.length) return {status: 0, data: {ok: false}};
      const what = r === null ? "Connection lost" : "The server is not answering";
      for (let s = RETRY_DELAYS[attempt]; s > 0; s--) {
        status(`${what}, retrying in ${s} s...`, "warn");
        await sleep(1000);
      }
      status(`${what}, retrying now...`, "warn");
    }
  }

  // every try failed: say what is kept and offer to try again by hand
  function offline(again, kept) {
    status("Connection lost. Check your internet connection, then press Try again." +
           (kept ? " " + kept : ""), "error");
    const b = $("task").hidden ? $("page-retry") : $("retry");
    b.hidden = false;
    b.onclick = () => { b.hidden = true; again(); };
  }

  // ------------------------------------------------------------------ drawing
  function el(name, attrs) {
    const e = document.createElementNS(NS, name);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    return e;
  }
  function centre(rc) { return [(rc[1] + 0.5) * cell, (rc[0] + 0.5) * cell]; }
  // the frame may be of other proportions than the view (a phone's is squarer than the
  // picture): the view is shown whole, centred ("meet"), at this many screen px per image px
  function shownScale(v) {
    const r = svg.getBoundingClientRect();
    return r.width > 0 && r.height > 0 ? Math.min(r.width / v.w, r.height / v.h) : 0;
  }

  // sizes are in screen pixels whatever the zoom: u is one screen pixel in image pixels
  function render() {
    const g = $("drawing");
    while (g.firstChild) g.removeChild(g.firstChild);
    if (!pts.length) return;
    svg.setAttribute("viewBox", `${view.x} ${view.y} ${view.w} ${view.h}`);
    const u = 1 / (shownScale(view) || 1);
    const line = pts.map((p) => p.join(",")).join(" ");
    g.appendChild(el("polyline", {points: line, fill: "none", stroke: "#ffffff",
      "stroke-width": 7 * u, "stroke-opacity": 0.75, "stroke-linejoin": "round",
      "stroke-linecap": "round"}));
    g.appendChild(el("polyline", {id: "path", points: line, fill: "none", stroke: "#1f4fd6",
      "stroke-width": 3.5 * u, "stroke-linejoin": "round", "stroke-linecap": "round"}));
    const drawn = [];  // a direction arrow on every third move, none on top of another
    let n = 0;
    for (let i = 1; i < pts.length; i++) {
      const [x0, y0] = pts[i - 1], [x1, y1] = pts[i];
      if (x0 === x1 && y0 === y1) continue;
      if (n++ % 3 !== 0) continue;
      const mx = (x0 + x1) / 2, my = (y0 + y1) / 2;
      if (drawn.some((q) => Math.hypot(q[0] - mx, q[1] - my) < 18 * u)) continue;
      drawn.push([mx, my]);
      const ang = Math.atan2(y1 - y0, x1 - x0) * 180 / Math.PI;
      g.appendChild(el("path", {d: `M ${-7 * u} ${-6 * u} L ${7 * u} 0 L ${-7 * u} ${6 * u} Z`,
        fill: "#ffd400", stroke: "#000", "stroke-width": u, class: "arrow",
        transform: `translate(${mx},${my}) rotate(${ang})`}));
    }
    const [sx, sy] = pts[0], [ex, ey] = pts[pts.length - 1];
    g.appendChild(el("circle", {id: "start", cx: sx, cy: sy, r: 8 * u, fill: "#19c23a",
      stroke: "#000", "stroke-width": 2 * u}));
    g.appendChild(el("rect", {id: "end", x: ex - 7 * u, y: ey - 7 * u, width: 14 * u,
      height: 14 * u, fill: "#e02020", stroke: "#000", "stroke-width": 2 * u}));
    g.appendChild(el("circle", {id: "walker", cx: sx, cy: sy, r: 6.5 * u, fill: "#fff",
      stroke: "#1f4fd6", "stroke-width": 3 * u}));
    place(performance.now());
  }

  // --------------------------------------------------------------------- zoom
  // the walk's neighbourhood: the walk's bounding box at WALK_PX screen pixels (or 70% of
  // the frame's shorter side) on its longer side, but no closer than MAX_ZOOM screen pixels
  // per image pixel (the image would only blur) and never smaller than the whole picture;
  // in the frame's proportions (so it fills the frame) as far as the picture reaches
  function walkBox() {
    const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
    return {x0: Math.min(...xs), x1: Math.max(...xs), y0: Math.min(...ys), y1: Math.max(...ys)};
  }
  function walkView() {
    const r = svg.getBoundingClientRect(), b = walkBox();
    const span = Math.max(b.x1 - b.x0, b.y1 - b.y0, 2 * cell);
    const full = shownScale({w: W, h: H});
    const px = Math.max(full, Math.min(Math.min(WALK_PX, 0.7 * Math.min(r.width, r.height)) / span,
                                       MAX_ZOOM));
    const w = Math.min(W, r.width / px), h = Math.min(H, r.height / px);
    const clamp = (v, lo, hi) => Math.min(Math.max(v, lo), hi);
    return {x: clamp((b.x0 + b.x1) / 2 - w / 2, 0, W - w), y: clamp((b.y0 + b.y1) / 2 - h / 2, 0, H - h),
            w: w, h: h};
  }
  function zoomWanted() {
    if (zoomChoice !== null) return zoomChoice;
    const px = shownScale({w: W, h: H});  // in the whole picture
    return px > 0 && px * cell < MIN_CELL_PX;
  }
  function applyZoom() {
    const on = pts.length > 0 && zoomWanted();
    view = on ? walkView() : {x: 0, y: 0, w: W, h: H};
    const really = view.w < W || view.h < H;
    if (svg.dataset.zoom !== (really ? "on" : "off") || task !== zoomedTask) {
      const note = $("zoom-note");  // shown again (its fade restarts) when the view changes
      note.hidden = true;
      if (really) { void note.offsetWidth; note.hidden = false; }
    }
    zoomedTask = task;
    svg.dataset.zoom = really ? "on" : "off";
    const b = $("zoom");
    b.setAttribute("aria-pressed", String(really));
    b.firstChild.textContent = really ? "Zoom out " : "Zoom in ";
    // a walk already shown large has nothing to zoom in on
    b.disabled = !really && pts.length > 0 && walkView().w >= W && walkView().h >= H;
    render();
  }
  function toggleZoom() {
    if (!task || $("zoom").disabled) return;
    zoomChoice = !(svg.dataset.zoom === "on");
    applyZoom();
  }

  // ------------------------------------------------------------------- replay
  // The walker's progress (in steps) is a pure function of the time: a virtual clock that
  // runs at the chosen speed while playing, clamped to [0, last step]. The first frame's
  // timestamp may come before t0, hence max(0, now - t0).
  const clock = {t0: 0, base: 0, speed: 1, playing: false};
  let anim = null;

  function virtual(now) {
    return clock.base + (clock.playing ? Math.max(0, now - clock.t0) * clock.speed : 0);
  }
  function stepAt(now) {
    const last = Math.max(pts.length - 1, 0);
    return Math.min(Math.max(virtual(now) * STEPS_PER_SECOND / 1000, 0), last);
  }
  function place(now) {
    const walker = $("walker");
    if (!walker || !pts.length) return;
    const s = stepAt(now);
    const i = Math.min(Math.floor(s), Math.max(pts.length - 2, 0));
    const f = Math.min(s - i, 1);
    const a = pts[i], b = pts[Math.min(i + 1, pts.length - 1)];
    walker.setAttribute("cx", (a[0] + (b[0] - a[0]) * f).toFixed(2));
    walker.setAttribute("cy", (a[1] + (b[1] - a[1]) * f).toFixed(2));
    svg.dataset.step = s.toFixed(3);   // the replay's progress, for tests and tools
  }
  function frame(now) {
    anim = null;
    place(now);
    if (clock.playing && stepAt(now) >= pts.length - 1) {
      clock.base = virtual(now);
      clock.playing = false;
      showPlaying();
    }
    if (clock.playing) anim = requestAnimationFrame(frame);
  }
  function run() { if (anim === null) anim = requestAnimationFrame(frame); }
  function showPlaying() {
    $("play").textContent = clock.playing ? "Pause" : "Play";
    svg.dataset.playing = String(clock.playing);
  }
  function replay() {
    if (!task) return;
    if (episodes) { player.replay(); return; }
    Object.assign(clock, {t0: performance.now(), base: 0, playing: true});
    place(clock.t0);
    showPlaying();
    run();
  }
  function togglePlay() {
    if (!task) return;
    if (episodes) { player.toggle(); return; }
    const now = performance.now();
    if (clock.playing) {
      Object.assign(clock, {base: virtual(now), playing: false});
    } else if (stepAt(now) >= pts.length - 1) {
      replay();
      return;
    } else {
      Object.assign(clock, {t0: now, playing: true});
      run();
    }
    showPlaying();
  }
  function setSpeed(x) {
    if (episodes) { player.setSpeed(x); return; }
    const now = performance.now();
    Object.assign(clock, {base: virtual(now), t0: now, speed: x});
  }
  function stop() {
    if (episodes) player.pause();
    if (anim !== null) cancelAnimationFrame(anim);
    anim = null;
    clock.playing = false;
  }

  // -------------------------------------------------------------------- scale
  const sc = window.DmirlScale(scale, fmt);  // scale.js
  const values = sc.values, middle = sc.middle, digitValue = sc.digitValue;
  const range = $("score-range");

  function setValue(v) {
    value = v;
    const out = $("score-value");
    out.textContent = v === null ? "not set" : String(v);
    out.classList.toggle("unset", v === null);
    const label = scale.kind === "points" && v !== null ? scale.points.find((q) => q[0] === v) : null;
    $("score-label").textContent = label ? label[1] : "";
    if (scale.kind === "points") {
      document.querySelectorAll('input[name="score"]').forEach((r) => {
        r.checked = v !== null && parseFloat(r.value) === v;
      });
    } else {
      range.value = String(v === null ? middle : v);
      range.classList.toggle("unset", v === null);
    }
  }
  function stepBy(d) {
    if (busy) return;
    if (value === null) { setValue(middle); return; }
    setValue(sc.stepFrom(value, d));
  }
  function digit(d) {
    if (busy) return;
    const v = digitValue(d);
    if (v !== null) setValue(v);
  }
  function ticks() {
    const box = $("ticks");
    if (!box) return;
    let marks = values;
    if (values.length > 11) {
      const ints = values.filter((v) => Number.isInteger(v));
      marks = ints.length >= 2 && ints.length <= 11 ? ints : [values[0], middle, values[values.length - 1]];
    }
    for (const v of marks) {
      const s = document.createElement("span");
      s.textContent = String(v);
      const frac = (v - scale.lo) / (scale.hi - scale.lo);
      s.style.left = `calc(var(--thumb) / 2 + (100% - var(--thumb)) * ${frac})`;
      box.appendChild(s);
    }
  }

  // ------------------------------------------------------------ countdowns
  function tick() {
    const now = performance.now();
    const lease = $("lease");
    if (task && leaseDeadline !== null && (leaseDeadline - now) / 1000 <= LEASE_WARNING) {
      const left = Math.ceil((leaseDeadline - now) / 1000);
      lease.hidden = false;
      lease.classList.toggle("over", left <= 0);
      lease.textContent = left > 0
        ? `Time left for this ${NOUN}: ${left} s`
        : `Time is up for this ${NOUN}: a score for it can no longer be saved. Press Submit for the next ${NOUN}.`;
    } else {
      lease.hidden = true;
    }
    const left = undoUntil === null ? null : Math.ceil((undoUntil - now) / 1000);
    $("undo").disabled = left !== null && left <= 0;
    $("undo-left").textContent = left !== null && left > 0 ? `${left} s` : "";
    // the last walk's answer can still be undone from the thank-you page
    $("finished-undo").hidden = !(left !== null && left > 0);
    $("finished-undo-left").textContent = left !== null && left > 0 ? `(${left} s)` : "";
  }

  // ----------------------------------------------------------------- the flow
  function show(section) {
    for (const id of ["consent", "instructions", "task", "finished"]) $(id).hidden = (id !== section);
    document.querySelector("main.judge").classList.toggle("tasking", section === "task");
    if (section === "task") { $("page-status").textContent = ""; $("page-retry").hidden = true; }
  }
  function progress(p, current) {
    if (!p) return;
    $("progress").textContent = `${Math.min(p.done + (current ? 1 : 0), p.total)} of ${p.total}`;
    if (typeof p.cant_judge_max === "number") {
      cantLeft = Math.max(0, p.cant_judge_max - (p.cant_judge || 0));
      $("cant-left").textContent = `(${cantLeft} left)`;
      $("cant").disabled = cantLeft <= 0;
      $("cant").title = cantLeft > 0 ? `skip this ${NOUN}: you cannot judge it (S)`
        : "you have used all your \"can't judge\" answers: please give a score";
    }
  }

  // the instructions: before the first task, and again on I or the header's button
  let before = null;  // the section shown before the instructions were opened
  function openInstructions() {
    if (!$("instructions").hidden || !$("consent").hidden) return;
    before = $("task").hidden ? ($("finished").hidden ? null : "finished") : "task";
    stop();
    $("instructions-close").firstChild.textContent = before ? "Back " : "Start ";
    show("instructions");
    drawAnchors();
    anchorPlayers.forEach((p) => p.play());
    window.scrollTo(0, 0);
  }
  function closeInstructions() {
    if ($("instructions").hidden) return;
    anchorPlayers.forEach((p) => p.pause());
    const back = before;
    before = null;
    if (back === "task" && task) { show("task"); applyZoom(); replay(); }
    else if (back === "finished") show("finished");
    else next();
  }
  // each example walk on its own small picture, zoomed to the walk, its score beside it
  let anchorsDrawn = false;
  function drawAnchors() {
    const box = $("anchors");
    if (!box || anchorsDrawn) return;
    anchorsDrawn = true;
    if (episodes) { drawEpisodeAnchors(box); return; }
    for (const a of boot.anchors) {
      const p = a.cells.map(centre);
      const xs = p.map((q) => q[0]), ys = p.map((q) => q[1]);
      const m = 3 * cell;
      let x0 = Math.max(0, Math.min(...xs) - m), y0 = Math.max(0, Math.min(...ys) - m);
      let w = Math.min(W, Math.max(...xs) + m) - x0, h = Math.min(H, Math.max(...ys) + m) - y0;
      const side = Math.max(w, h * 1.25, 8 * cell);  // a 5:4 frame around the walk
      const fw = Math.min(W, side), fh = Math.min(H, side / 1.25);
      x0 = Math.min(Math.max(0, x0 + w / 2 - fw / 2), W - fw);
      y0 = Math.min(Math.max(0, y0 + h / 2 - fh / 2), H - fh);
      const u = fw / 240;  // the thumbnail is about 240 px wide
      const fig = document.createElement("figure");
      fig.className = "anchor";
      const s = el("svg", {viewBox: `${x0} ${y0} ${fw} ${fh}`, role: "img",
        "aria-label": `an example walk scored ${fmt(a.reference)}`});
      s.appendChild(el("image", {href: root + "/image.png", x: 0, y: 0, width: W, height: H}));
      const line = p.map((q) => q.join(",")).join(" ");
      s.appendChild(el("polyline", {points: line, fill: "none", stroke: "#fff", "stroke-width": 6 * u,
        "stroke-opacity": 0.75, "stroke-linejoin": "round"}));
      s.appendChild(el("polyline", {points: line, fill: "none", stroke: "#1f4fd6", "stroke-width": 3 * u,
        "stroke-linejoin": "round"}));
      s.appendChild(el("circle", {cx: p[0][0], cy: p[0][1], r: 6 * u, fill: "#19c23a", stroke: "#000",
        "stroke-width": 1.5 * u}));
      const e = p[p.length - 1];
      s.appendChild(el("rect", {x: e[0] - 5 * u, y: e[1] - 5 * u, width: 10 * u, height: 10 * u,
        fill: "#e02020", stroke: "#000", "stroke-width": 1.5 * u}));
      const cap = document.createElement("figcaption");
      cap.textContent = `Score ${fmt(a.reference)}`;
      fig.appendChild(s);
      fig.appendChild(cap);
      box.appendChild(fig);
    }
  }

  const anchorPlayers = [];  // paused while the instructions are closed
  // each example episode plays in a loop on its own small canvas; a click pauses it
  function drawEpisodeAnchors(box) {
    for (const a of boot.anchors) {
      const fig = document.createElement("figure");
      fig.className = "anchor";
      const c = document.createElement("canvas");
      c.width = boot.episode.frame_width; c.height = boot.episode.frame_height;
      c.setAttribute("role", "img");
      c.setAttribute("aria-label", `an example episode scored ${fmt(a.reference)}`);
      const cap = document.createElement("figcaption");
      cap.textContent = `Score ${fmt(a.reference)}`;
      fig.appendChild(c);
      fig.appendChild(cap);
      box.appendChild(fig);
      const p = window.DmirlPlayer({canvas: c, fps: boot.episode.fps, loop: true});
      anchorPlayers.push(p);
      c.addEventListener("click", () => p.toggle());
      p.load(`${root}/anchor-frames/${a.position}`).then((ok) => { if (ok) p.play(); })
        .catch(() => { cap.textContent += " (could not be loaded)"; });
    }
  }

  function finished(d) {
    task = null; pts = []; leaseDeadline = null; practice = false;
    stop();
    show("finished");
    $("finished-title").textContent = d.state === "done" ? "All done"
      : d.state === "failed" ? "Thank you" : d.state === "full" ? "The study is full" : "Please wait";
    $("finished-message").textContent = d.message;
    progress(d.progress, false);
    $("completion").hidden = true;
    if (pollTimer !== null) { clearTimeout(pollTimer); pollTimer = null; }
    if (typeof d.poll_after === "number" && !d.completion_code) {
      pollTimer = setTimeout(() => { pollTimer = null; next(); }, d.poll_after * 1000);
    }
    if (d.exit_question) {
      $("exit-question").textContent = d.exit_question;
      $("exit").hidden = false;
      $("exit-send").onclick = () => sendExit($("exit-answer").value, d);
      $("exit-skip").onclick = () => sendExit("", d);
      return;
    }
    $("exit").hidden = true;
    complete(d);
  }
  async function sendExit(text, d) {
    const r = await post("/api/exit", {answer: text.slice(0, 1000)});
    if (r.status === 0) { offline(() => sendExit(text, d), ""); return; }
    if (r.status !== 200 && r.status !== 409) { status(plain(r), "error"); return; }
    $("exit").hidden = true;
    complete(d);
  }
  // the completion code, and the study site's completion URL (after a moment to read it)
  function complete(d) {
    if (!d.completion_code) return;
    $("completion-code").textContent = d.completion_code;
    $("completion").hidden = false;
    if (d.completion_url) {
      $("redirect-link").href = d.completion_url;
      $("redirect").hidden = false;
      setTimeout(() => { window.location.assign(d.completion_url); }, 2500);
    }
  }

  async function next() {
    const r = await post("/api/next", {});
    if (r.status === 0) { offline(next, ""); return false; }
    if (r.status !== 200) { status(plain(r), "error"); return false; }
    const d = r.data;
    if (d.state !== "task" && d.state !== "practice") { finished(d); return true; }
    task = d.task;
    practice = d.state === "practice";
    feedback = false;
    $("feedback").hidden = true;
    lockAnswer(false);
    $("practice-note").hidden = !practice;
    if (practice) {
      $("practice-note").textContent = `${d.message} (does not count): after your answer ` +
        "you see the score we expected.";
    }
    pts = episodes ? [] : task.cells.map(centre);
    leaseDeadline = typeof task.lease_expires_in === "number"
      ? performance.now() + task.lease_expires_in * 1000 : null;
    setValue(null);
    show("task");
    progress(d.progress, !practice);
    if (practice) $("progress").textContent = "Practice";
    $("cant").disabled = practice || cantLeft === 0;
    $("cant-left").hidden = practice;
    applyZoom();
    if (episodes) loadEpisode(task); else replay();
    tick();
    return true;
  }

  // the scale and Submit, greyed while a practice answer's feedback is on screen
  function lockAnswer(on) {
    $("scale-form").querySelector("fieldset").disabled = on;
    $("submit").disabled = on;
  }
  // after a practice answer: the expected score beside the judge's, until Next
  function showFeedback(ack) {
    feedback = true;
    const diff = Math.abs(ack.value - ack.reference);
    const near = diff <= (scale.hi - scale.lo) * 0.15;
    $("feedback-text").textContent = `You gave ${fmt(ack.value)}; the expected score was ` +
      `${fmt(ack.reference)}. ` + (diff < 1e-9 ? "Exactly right!" : near ? "Close." :
      ack.value > ack.reference ? `This ${NOUN} is worse than you thought.` :
      `This ${NOUN} is better than you thought.`);
    $("feedback").className = "feedback " + (near ? "near" : "far");
    $("feedback").hidden = false;
    lockAnswer(true);  // the answer is given: only "Next" is left to press
    status("", "");
  }

  // send an answer (score or can't judge); on a lost connection the same body goes again
  // The answer and the loading of the next walk are one busy period: a second Enter, a digit
  // or a click on the scale before the next walk is shown would belong to no walk.
  async function answer(path, body, what) {
    busy = true;
    try {
      await answerNow(path, body, what);
    } finally {
      busy = false;
    }
  }
  async function answerNow(path, body, what) {
    const r = await post(path, body);
    const score = what.kind === "score" ? `your score ${fmt(what.value)}` : "your answer";
    if (r.status === 200 && r.data.kind === "practice") {
      showFeedback(r.data);
    } else if (r.status === 200) {
      lastAnswer = what;
      undoUntil = performance.now() + boot.undo_window * 1000;
      status(what.kind === "score" ? `Saved: ${fmt(what.value)} for the last ${NOUN}.`
                                   : `Recorded: you can't judge the last ${NOUN}.`, "ok");
      await next();
      tick();
    } else if (r.status === 410) {
      status(`Your claim on that ${NOUN} expired, so ${score} was not saved. The next ${NOUN} is loaded.`, "error");
      await next();
    } else if (r.status === 409 || r.status === 404) {
      status(plain(r) + ` The next ${NOUN} is loaded.`, "error");
      await next();
    } else if (r.status === 0) {
      offline(() => answer(path, body, what),
              what.kind === "score" ? `Your score ${fmt(what.value)} is kept.` : "");
    } else {
      // 425: too soon (watch the walk first); 422: the "can't judge" answers are used up
      status(plain(r), "error");
      if (r.status === 422 && what.kind === "cant" && !practice) {
        cantLeft = 0;
        $("cant").disabled = true;
      }
    }
  }

  function submit() {
    if (feedback) { next(); return; }
    if (!task || busy) return;
    if (value === null && leaseDeadline !== null && performance.now() >= leaseDeadline) {
      next();  // the claim is over and nothing was chosen: just go on
      return;
    }
    if (value === null) {
      status("Choose a score first: " + (scale.kind === "points" ? "click a point or press its number."
        : "click on the scale, press a digit or use the arrow keys."), "error");
      return;
    }
    answer("/api/score", {task_id: task.task_id, value: value, client_submission_id: newId()},
           {kind: "score", value: value, task_id: task.task_id});
  }
  function cantJudge() {
    if (!task || busy || feedback) return;
    if (practice) {
      status(`Practice ${NOUN}s need a score: they help you learn the scale.`, "error");
      return;
    }
    if (cantLeft === 0) {
      status(`You have used all your "can't judge" answers: please give this ${NOUN} a score.`, "error");
      return;
    }
    answer("/api/cant-judge", {task_id: task.task_id, client_submission_id: newId()},
           {kind: "cant", value: null, task_id: task.task_id});
  }
  async function undo(body) {
    if (busy || feedback || (!$("task").hidden && $("undo").disabled)) return;
    body = body || {client_submission_id: newId()};
    busy = true;
    const r = await post("/api/undo", body);
    if (r.status === 200) {
      undoUntil = 0;  // only the last answer can be undone
      const was = lastAnswer;
      lastAnswer = null;
      const kind = r.data.undone === "cant_judge" ? "your \"can't judge\"" : "your score";
      const v = was && was.kind === "score" ? was.value : null;
      try { await next(); } finally { busy = false; }
      const same = task && r.data.task_id && task.task_id === r.data.task_id;
      if (same && v !== null) setValue(v);
      status(`Undone: ${same && v !== null ? "your score " + fmt(v) : kind} was withdrawn` +
             (same ? `; that ${NOUN} is shown again.` : "."), "ok");
      tick();
    } else if (r.status === 0) {
      busy = false;
      offline(() => undo(body), "");
    } else {
      busy = false;
      if (r.status === 409) undoUntil = 0;
      status(plain(r), "error");
      tick();
    }
  }

  function newId() {
    const a = new Uint8Array(16);
    crypto.getRandomValues(a);
    return Array.from(a, (b) => b.toString(16).padStart(2, "0")).join("");
  }

  // ----------------------------------------------------------------- wiring
  // a mouse or touch click leaves no focus behind, so Enter and space keep their page-wide
  // meaning; keyboard users (who tab to a button) keep the focus
  document.querySelectorAll("button").forEach((b) => b.addEventListener("click", (e) => {
    if (e.detail > 0) b.blur();
  }));
  $("submit").addEventListener("click", submit);
  $("feedback-next").addEventListener("click", () => { if (feedback) next(); });
  $("show-instructions").addEventListener("click", openInstructions);
  $("instructions-close").addEventListener("click", closeInstructions);
  $("exit").addEventListener("submit", (e) => e.preventDefault());
  $("cant").addEventListener("click", cantJudge);
  $("undo").addEventListener("click", () => undo());
  $("finished-undo").addEventListener("click", () => undo());
  $("replay").addEventListener("click", replay);
  $("play").addEventListener("click", togglePlay);
  $("zoom").addEventListener("click", toggleZoom);
  $("speed").addEventListener("change", (e) => setSpeed(parseFloat(e.target.value)));
  if (episodes) {
    $("step-back").addEventListener("click", () => { if (task) player.step(-1); });
    $("step-fwd").addEventListener("click", () => { if (task) player.step(1); });
    $("scrub").addEventListener("input", (e) => { if (task) player.seek(parseInt(e.target.value, 10)); });
  }
  $("scale-form").addEventListener("submit", (e) => e.preventDefault());
  if (scale.kind === "points") {
    document.querySelectorAll('input[name="score"]').forEach((r) =>
      r.addEventListener("change", () => setValue(busy ? value : parseFloat(r.value))));
  } else {
    // "input" when the thumb moves; "change" also when the judge clicks where the hidden
    // thumb rests (the middle), which is a choice too
    // while an answer is being sent the scale keeps the value that was sent
    const fromRange = () => { if (busy) setValue(value); else setValue(parseFloat(range.value)); };
    range.addEventListener("input", fromRange);
    range.addEventListener("change", fromRange);
  }
  document.addEventListener("keydown", (e) => {
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    const k = e.key, t = e.target;
    if (t && (t.tagName === "TEXTAREA" || t.tagName === "SELECT")) return;
    if (!$("instructions").hidden) {
      if (k === "i" || k === "I" || k === "Escape" || (k === "Enter" && !(t && t.tagName === "BUTTON"))) {
        e.preventDefault();
        closeInstructions();
      }
      return;
    }
    if ((k === "i" || k === "I") && $("consent").hidden) { e.preventDefault(); openInstructions(); return; }
    if ($("task").hidden) {
      if (!$("finished-undo").hidden && (k === "u" || k === "U")) undo();
      return;
    }
    if (t && t.tagName === "BUTTON" && (k === "Enter" || k === " ")) return;
    let done = true;
    if (busy && (/^[0-9]$/.test(k) || k === "Home" || k === "End")) { e.preventDefault(); return; }
    if (/^[0-9]$/.test(k)) digit(parseInt(k, 10));
    else if (k === "ArrowRight" || k === "ArrowUp") stepBy(1);
    else if (k === "ArrowLeft" || k === "ArrowDown") stepBy(-1);
    else if (k === "Home") setValue(values[0]);
    else if (k === "End") setValue(values[values.length - 1]);
    else if (k === "Enter") submit();
    else if (k === "r" || k === "R") replay();
    else if (k === "s" || k === "S") cantJudge();
    else if (k === "u" || k === "U") undo();
    else if (k === "z" || k === "Z") toggleZoom();
    else if (k === " ") togglePlay();
    else if (episodes && k === ",") { if (task) player.step(-1); }
    else if (episodes && k === ".") { if (task) player.step(1); }
    else done = false;
    if (done) e.preventDefault();
  });
  $("consent-agree").addEventListener("click", async () => {
    const r = await post("/api/consent", {agree: true});
    if (r.status === 200) { if (boot.instructions_first) openInstructions(); else next(); }
    else if (r.status === 0) offline(() => $("consent-agree").click(), "");
    else status(plain(r), "error");
  });
  if (window.ResizeObserver) {
    let last = "";
    new ResizeObserver(() => {
      const r = svg.getBoundingClientRect(), size = `${Math.round(r.width)}x${Math.round(r.height)}`;
      if (task && size !== last) { last = size; applyZoom(); }
    }).observe(svg);
  }
  // the image may load before this script runs: ask for it again (it is cached)
  const probe = new Image();
  probe.onload = () => { svg.dataset.image = "loaded"; };
  probe.src = $("terrain").getAttribute("href");

  $("digit-help").textContent = sc.digitHelp();
  $("arrow-help").textContent = scale.kind === "points"
    ? "one point down / up; first press: the middle one"
    : `one step (${scale.step}) down / up; first press: ${fmt(middle)}`;
  ticks();
  setValue(null);
  setInterval(tick, 250);
  if (boot.consent_required) show("consent");
  else if (boot.instructions_first) openInstructions();
  else next();
})();
