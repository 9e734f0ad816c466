// The episode player of the judge's page: an episode's frames on a canvas, played at the
// study's frame rate times the chosen speed, paused, stepped one frame, scrubbed.
// Plain JS, no build step. The frames come in one request, packed by dmirl.judge.frames
// ("DMF1", n, n uint32 byte lengths, then n WebP files), and are all decoded before the
// first is shown, so playback never waits on the network or a decoder.
(function () {
  "use strict";

  function unpack(buf) {
    const v = new DataView(buf);
    const magic = String.fromCharCode(v.getUint8(0), v.getUint8(1), v.getUint8(2), v.getUint8(3));
    if (magic !== "DMF1") throw new Error("not a packed frame file");
    const n = v.getUint32(4, true);
    const out = [];
    let pos = 8 + 4 * n;
    for (let i = 0; i < n; i++) {
      const len = v.getUint32(8 + 4 * i, true);
      out.push(new Blob([buf.slice(pos, pos + len)], {type: "image/webp"}));
      pos += len;
    }
    return out;
  }

  // opts: canvas, fps (frames per second at 1x), onState(player) after every change of
  // frame, play state or loading; scrubber (an <input type=range>, optional)
  function Player(opts) {
    const canvas = opts.canvas, ctx2d = canvas.getContext("2d");
    const fps = opts.fps || 30;
    const onState = opts.onState || function () {};
    const p = {frames: [], index: 0, playing: false, speed: 1, loading: false, loop: !!opts.loop};
    // the position (in frames) is a pure function of the time: base + elapsed * fps * speed
    let t0 = 0, base = 0, anim = null, token = 0;

    function pos(now) {
      return base + (p.playing ? Math.max(0, now - t0) / 1000 * fps * p.speed : 0);
    }
    function draw(i) {
      const f = p.frames[i];
      if (!f) return;
      if (canvas.width !== f.width || canvas.height !== f.height) {
        canvas.width = f.width;
        canvas.height = f.height;
        canvas.style.setProperty("--ar", String(f.width / f.height));
      }
      ctx2d.drawImage(f, 0, 0);
      p.index = i;
      canvas.dataset.frame = String(i);   // for tests and tools
      if (opts.scrubber) opts.scrubber.value = String(i);
    }
    function tick(now) {
      anim = null;
      const last = p.frames.length - 1;
      let i = Math.floor(pos(now)), ended = false;
      if (p.loop && i > last) { t0 = now; base = 0; i = 0; }
      else if (i >= last) { i = last; base = last; p.playing = false; ended = true; }
      const changed = i !== p.index;
      if (changed) draw(i);
      if (p.playing) anim = requestAnimationFrame(tick);
      if (changed || ended) onState(p);
    }
    function run() { if (anim === null && p.playing) anim = requestAnimationFrame(tick); }
    function halt() {
      if (anim !== null) cancelAnimationFrame(anim);
      anim = null;
    }

    p.load = async function (url) {
      const mine = ++token;
      halt();
      p.playing = false; p.loading = true; p.frames = []; p.index = 0;
      canvas.dataset.frame = "";
      canvas.dataset.loaded = "false";
      onState(p);
      const r = await fetch(url, {credentials: "same-origin"});
      if (!r.ok) throw new Error(`frames: error ${r.status}`);
      const blobs = unpack(await r.arrayBuffer());
      const frames = await Promise.all(blobs.map((b) => createImageBitmap(b)));
      if (mine !== token) return false;  // another episode was asked for meanwhile
      p.frames = frames; p.loading = false;
      if (opts.scrubber) { opts.scrubber.max = String(Math.max(frames.length - 1, 0)); }
      base = 0;
      draw(0);
      canvas.dataset.loaded = "true";
      onState(p);
      return true;
    };
    p.play = function () {
      if (!p.frames.length || p.playing) return;
      if (p.index >= p.frames.length - 1) base = 0;  // at the end: from the start again
      else base = p.index;
      t0 = performance.now();
      p.playing = true;
      run();
      onState(p);
    };
    p.pause = function () {
      if (!p.playing) return;
      base = Math.min(Math.floor(pos(performance.now())), p.frames.length - 1);
      p.playing = false;
      halt();
      draw(base);
      onState(p);
    };
    p.toggle = function () { if (p.playing) p.pause(); else p.play(); };
    p.replay = function () {
      if (!p.frames.length) return;
      halt();
      p.playing = false;
      base = 0;
      draw(0);
      p.play();
    };
    p.seek = function (i) {
      if (!p.frames.length) return;
      const was = p.playing;
      if (was) p.pause();
      base = Math.max(0, Math.min(p.frames.length - 1, Math.round(i)));
      draw(base);
      onState(p);
    };
    p.step = function (d) { p.pause(); p.seek(p.index + d); };
    p.setSpeed = function (x) {
      const now = performance.now();
      base = pos(now); t0 = now;
      p.speed = x;
    };
    p.stop = function () { p.pause(); };
    p.clear = function () {
      ++token;
      halt();
      p.playing = false; p.frames = []; p.index = 0;
      ctx2d.clearRect(0, 0, canvas.width, canvas.height);
    };
    return p;
  }

  window.DmirlPlayer = Player;
})();
