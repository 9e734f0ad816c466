// The judge's scale as numbers: its values, the middle one, the nearest value to a
// number, and what each digit key sets (with the help line the page shows for them).
// Plain JS, no build step; judge.js calls DmirlScale(boot.scale, fmt) once.
(function () {
  "use strict";

  // scale: {kind: "range", lo, hi, step} or {kind: "points", points: [[value, label]...]};
  // fmt(v): how the page writes a value
  function DmirlScale(scale, fmt) {
    const values = (function () {
      if (scale.kind === "points") return scale.points.map((p) => p[0]);
      const out = [], n = Math.round((scale.hi - scale.lo) / scale.step);
      for (let i = 0; i <= n; i++) out.push(+(scale.lo + i * scale.step).toFixed(10));
      return out;
    })();
    const middle = values[Math.floor((values.length - 1) / 2)];

    function nearestIndex(v) {
      let best = 0;
      values.forEach((x, i) => { if (Math.abs(x - v) < Math.abs(values[best] - v)) best = i; });
      return best;
    }
    const onScale = (d) => values.some((x) => Math.abs(x - d) < 1e-9);
    // On a range scale that has most digits on it (0-10, 1-7, 0-100, -5-5) a digit sets its
    // own value; on a short range (0-1, 0-2) digit d sets the value nearest d tenths of the
    // way from the lowest to the highest. The help on the page is made from this function.
    const digitsAreValues = scale.kind !== "points" &&
      [0, 1, 2, 3, 4, 5, 6, 7, 8, 9].filter(onScale).length >= 5;
    function digitValue(d) {
      if (scale.kind === "points") return d >= 1 && d <= values.length ? values[d - 1] : null;
      if (digitsAreValues) return onScale(d) ? values[nearestIndex(d)] : null;
      return values[nearestIndex(scale.lo + (scale.hi - scale.lo) * d / 10)];
    }
    function digitHelp() {
      const ds = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9].filter((d) => digitValue(d) !== null);
      if (!ds.length) return "not used on this scale";
      const span = `${ds[0]}\u2013${ds[ds.length - 1]}`;
      const rest = ds.length < 10 ? "; other digits do nothing" : "";
      if (scale.kind === "points") return `${span}: pick that point (its number above)${rest}`;
      if (digitsAreValues) return `${span}: set the score to that number${rest}`;
      return ds.map((d) => `${d} \u2192 ${fmt(digitValue(d))}`).join(", ");
    }
    // the value d places above or below v (clamped to the ends)
    function stepFrom(v, d) {
      return values[Math.max(0, Math.min(values.length - 1, nearestIndex(v) + d))];
    }
    return {values, middle, nearestIndex, digitValue, digitHelp, stepFrom};
  }

  window.DmirlScale = DmirlScale;
})();
