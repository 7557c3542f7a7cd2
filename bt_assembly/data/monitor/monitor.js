/* bt-assembly monitor: draws a behaviour tree's tick log (replayed or live over server-sent
   events). Data format: bt_assembly/monitor/model.py. No external code. */
(function () {
  "use strict";
  var NS = "http://www.w3.org/2000/svg";
  var STATUS = { R: "RUNNING", S: "SUCCESS", F: "FAILURE", "-": "INVALID" };
  var PLOTS = [
    { id: "force", title: "contact force [N]", lines: ["|F|", "Fx", "Fy", "Fz"] },
    { id: "torque", title: "contact torque [N m]", lines: ["Tx", "Ty", "Tz"] },
    { id: "pose", title: "pose error [mm, mrad]", lines: ["|e| mm", "ex", "ey", "ez", "|r| mrad"] },
    { id: "depth", title: "true insertion depth [mm]", lines: ["depth"] }
  ];
  var COLOURS = ["#000", "#d32f2f", "#388e3c", "#1976d2", "#8e24aa"];
  var D, nodes = [], kids = [], els = [], ticks = [], series = {}, fb = [], skillActive = [];
  var cur = -1, follow = true, timer = null, sel = -1, hover = -1, dirty = false;
  var view = null, source = null;

  var MEMORY = "\u24c2", measure = null;
  function text9(s) {
    measure = measure || document.createElement("canvas").getContext("2d");
    measure.font = "9px Helvetica, Arial, sans-serif";
    return measure.measureText(s).width;
  }
  function $(id) { return document.getElementById(id); }
  function el(tag, attrs, parent, ns) {
    var e = ns ? document.createElementNS(NS, tag) : document.createElement(tag);
    for (var k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }
  function fail(msg) {
    var e = $("error");
    e.textContent = msg;
    e.hidden = false;
    document.body.setAttribute("data-state", "error");
    if (source) source.close();
  }
  function fmt(x, d) { return typeof x === "number" && isFinite(x) ? x.toFixed(d) : "-"; }

  /* ---- tree ---------------------------------------------------------------------------- */
  function outline(n) {
    var x0 = n.x - n.w / 2, x1 = n.x + n.w / 2, y0 = n.y - n.h / 2, y1 = n.y + n.h / 2, c, s;
    if (n.shape === "octagon") {
      c = Math.min(n.h * 0.3, n.w * 0.2);
      return [[x0 + c, y0], [x1 - c, y0], [x1, y0 + c], [x1, y1 - c], [x1 - c, y1], [x0 + c, y1],
        [x0, y1 - c], [x0, y0 + c]];
    }
    if (n.shape === "parallelogram") {
      s = n.h * 0.45;
      return [[x0 + s, y0], [x1, y0], [x1 - s, y1], [x0, y1]];
    }
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
  }
  function drawTree() {
    var svg = $("tree"), L = D.layout, edges = el("g", {}, svg, 1), gn = el("g", {}, svg, 1);
    nodes.forEach(function (n, i) {
      kids.push([]);
      if (n.parent >= 0) {
        var p = nodes[n.parent], sy = p.y + p.h / 2, ey = n.y - n.h / 2, my = (sy + ey) / 2;
        kids[n.parent].push(i);
        el("path", { "class": "edge", d: "M" + p.x + "," + sy + " C" + p.x + "," + my + " " + n.x +
          "," + my + " " + n.x + "," + ey }, edges, 1);
      }
    });
    nodes.forEach(function (n, i) {
      var g = el("g", { "class": "node st-", "data-key": n.key, "data-i": i }, gn, 1), shape;
      if (n.shape === "ellipse") {
        shape = el("ellipse", { cx: n.x, cy: n.y, rx: n.w / 2, ry: n.h / 2 }, g, 1);
      } else {
        shape = el("polygon", { points: outline(n).map(function (p) { return p.join(","); }).join(" ") }, g, 1);
      }
      shape.setAttribute("class", "shape");
      shape.setAttribute("stroke", n.fill === "ghostwhite" ? "#999" : n.fill);
      var label = n.label, dx = 0;
      if (label.charAt(0) === MEMORY) {  /* drawn, not a glyph: few fonts have the circled M */
        label = label.slice(1).trim();
        dx = 5;
        var lx = n.x - text9(label) / 2 - 4;
        el("circle", { cx: lx, cy: n.y, r: 4.5, "class": "mem" }, g, 1);
        el("text", { x: lx, y: n.y + 2.5, "text-anchor": "middle", "class": "memt" }, g, 1).textContent = "M";
      }
      var lines = label.split("\n"), t = el("text", { "text-anchor": "middle" }, g, 1);
      lines.forEach(function (s, j) {
        var sp = el("tspan", { x: n.x + dx, y: n.y + (j - (lines.length - 1) / 2) * 11 + 3 }, t, 1);
        sp.textContent = s;
      });
      g.addEventListener("mouseenter", function () { hover = i; showDetail(); });
      g.addEventListener("mouseleave", function () { hover = -1; showDetail(); });
      g.addEventListener("click", function (ev) { ev.stopPropagation(); sel = sel === i ? -1 : i; render(); });
      els.push(g);
    });
    fit();
    var drag = null;
    svg.addEventListener("mousedown", function (e) { drag = [e.clientX, e.clientY, view[0], view[1]]; });
    window.addEventListener("mouseup", function () { drag = null; });
    window.addEventListener("mousemove", function (e) {
      if (!drag) return;
      var k = view[2] / svg.clientWidth;
      view[0] = drag[2] - (e.clientX - drag[0]) * k;
      view[1] = drag[3] - (e.clientY - drag[1]) * k;
      setView();
    });
    svg.addEventListener("wheel", function (e) {
      e.preventDefault();
      var r = svg.getBoundingClientRect(), f = e.deltaY > 0 ? 1.15 : 1 / 1.15;
      var k = view[2] / r.width, px = view[0] + (e.clientX - r.left) * k, py = view[1] + (e.clientY - r.top) * k;
      view = [px - (px - view[0]) * f, py - (py - view[1]) * f, view[2] * f, view[3] * f];
      setView();
    }, { passive: false });
    svg.addEventListener("click", function () { sel = -1; render(); });
    $("fit").addEventListener("click", fit);
  }
  function fit() {
    var svg = $("tree"), L = D.layout, w = svg.clientWidth || 800, h = svg.clientHeight || 500;
    var s = Math.max(L.width / w, L.height / h);
    view = [(L.width - w * s) / 2, (L.height - h * s) / 2, w * s, h * s];
    setView();
  }
  function setView() { $("tree").setAttribute("viewBox", view.join(" ")); }

  /* ---- data ---------------------------------------------------------------------------- */
  function num(v) { return typeof v === "number" ? v : NaN; }
  function push(name, v) { (series[name] = series[name] || []).push(v); }
  function addTick(c) {
    if (!c || typeof c.s !== "string" || c.s.length !== nodes.length) {
      throw new Error("tick " + (c && c.k) + " does not match the tree (" + nodes.length + " nodes)");
    }
    var i = ticks.length, v = c.v || {}, w = Array.isArray(v.wrench) ? v.wrench : [];
    ticks.push(c);
    for (var key in (c.f || {})) fb[+key].push([i, c.f[key]]);
    D.skills.forEach(function (n, j) {  /* a skill runs from its first tick to its first result */
      var sk = skillActive[j], code = c.s[n];
      if (code !== "-" && sk.first < 0) sk.first = i;
      if (sk.first >= 0 && sk.done < 0 && (code === "S" || code === "F")) sk.done = i;
    });
    push("t", typeof c.t === "number" ? c.t : i);
    var f = [num(w[0]), num(w[1]), num(w[2])];
    push("|F|", Math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]));
    push("Fx", f[0]); push("Fy", f[1]); push("Fz", f[2]);
    push("Tx", num(w[3])); push("Ty", num(w[4])); push("Tz", num(w[5]));
    var e = Array.isArray(v.pose_err_mm) ? v.pose_err_mm : [], r = Array.isArray(v.rot_err_mrad) ? v.rot_err_mrad : [];
    var ex = num(e[0]), ey = num(e[1]), ez = num(e[2]);
    push("|e| mm", Math.sqrt(ex * ex + ey * ey + ez * ez));
    push("ex", ex); push("ey", ey); push("ez", ez);
    push("|r| mrad", Math.sqrt(num(r[0]) * num(r[0]) + num(r[1]) * num(r[1]) + num(r[2]) * num(r[2])));
    push("depth", num(v.depth_true_mm));
  }
  function feedbackAt(n, k) {
    var a = fb[n], lo = 0, hi = a.length - 1, best = -1;
    while (lo <= hi) { var m = (lo + hi) >> 1; if (a[m][0] <= k) { best = m; lo = m + 1; } else hi = m - 1; }
    return best < 0 ? "" : a[best][1];
  }
  function tip(s) {
    var n = 0;
    for (;;) {
      var next = -1;
      kids[n].forEach(function (c) { if (s[c] !== "-") next = c; });
      if (next < 0) return n;
      n = next;
    }
  }

  /* ---- plots --------------------------------------------------------------------------- */
  function buildPlots() {
    var box = $("plots");
    PLOTS.forEach(function (p) {
      var d = el("div", { "class": "plot", id: "plot-" + p.id }, box), t = el("div", { "class": "title" }, d);
      t.textContent = p.title;
      p.lines.forEach(function (name, j) { var i = el("i", {}, t); i.style.color = COLOURS[j]; i.textContent = name; });
      p.canvas = el("canvas", {}, d);
      p.cursor = el("div", { "class": "cursor" }, d);
      p.canvas.addEventListener("click", function (e) {
        var r = p.canvas.getBoundingClientRect(), T = series.t || [];
        if (!T.length) return;
        var tt = T[0] + (e.clientX - r.left) / r.width * (T[T.length - 1] - T[0]);
        var lo = 0, hi = T.length - 1;
        while (lo < hi) { var m = (lo + hi) >> 1; if (T[m] < tt) lo = m + 1; else hi = m; }
        setTick(lo);
      });
    });
  }
  function drawPlots() {
    var T = series.t || [];
    PLOTS.forEach(function (p) {
      var c = p.canvas, W = c.clientWidth || 300, H = c.clientHeight || 110, ctx = c.getContext("2d");
      var r = window.devicePixelRatio || 1;
      if (c.width !== Math.round(W * r) || c.height !== Math.round(H * r)) {
        c.width = Math.round(W * r); c.height = Math.round(H * r);
      }
      ctx.setTransform(c.width / W, 0, 0, c.height / H, 0, 0);
      ctx.clearRect(0, 0, W, H);
      var lo = Infinity, hi = -Infinity;
      p.lines.forEach(function (name) {
        (series[name] || []).forEach(function (v) { if (isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; } });
      });
      p.empty = !(lo <= hi) || T.length < 1;
      if (p.empty) { ctx.fillStyle = "#888"; ctx.fillText("not in this log", 8, 20); return; }
      if (hi - lo < 1e-9) { hi += 1; lo -= 1; }
      var pad = (hi - lo) * 0.05, t0 = T[0], t1 = T[T.length - 1] > t0 ? T[T.length - 1] : t0 + 1;
      lo -= pad; hi += pad;
      var X = function (t) { return 40 + (t - t0) / (t1 - t0) * (W - 44); };
      var Y = function (v) { return 4 + (hi - v) / (hi - lo) * (H - 18); };
      ctx.strokeStyle = "#ccc"; ctx.fillStyle = "#666"; ctx.font = "10px sans-serif"; ctx.lineWidth = 1;
      [lo + pad, (lo + hi) / 2, hi - pad].forEach(function (v) {
        ctx.beginPath(); ctx.moveTo(40, Y(v)); ctx.lineTo(W - 4, Y(v)); ctx.stroke();
        ctx.fillText(v.toPrecision(3), 2, Y(v) + 3);
      });
      ctx.fillText(fmt(t0, 1) + " s", 40, H - 2); ctx.fillText(fmt(t1, 1) + " s", W - 40, H - 2);
      p.lines.forEach(function (name, j) {
        var a = series[name] || [], step = Math.max(1, Math.floor(a.length / (2 * W))), pen = false;
        ctx.strokeStyle = COLOURS[j]; ctx.lineWidth = j === 0 ? 1.5 : 1; ctx.beginPath();
        for (var i = 0; i < a.length; i += step) {
          if (!isFinite(a[i])) { pen = false; continue; }
          if (pen) ctx.lineTo(X(T[i]), Y(a[i])); else ctx.moveTo(X(T[i]), Y(a[i]));
          pen = true;
        }
        ctx.stroke();
      });
      p.X = X;
    });
  }
  function placeCursors() {
    PLOTS.forEach(function (p) {
      if (p.empty || !p.X || cur < 0) { p.cursor.style.display = "none"; return; }
      p.cursor.style.display = "block";
      p.cursor.style.left = p.X(series.t[cur]) + "px";
    });
  }

  /* ---- panels -------------------------------------------------------------------------- */
  function showDetail() {
    var n = hover >= 0 ? hover : sel, d = $("detail");
    if (n < 0 || cur < 0) { d.textContent = "hover or click a node for its feedback"; return; }
    var st = STATUS[ticks[cur].s[n]], msg = feedbackAt(n, cur);
    d.textContent = nodes[n].key + "  [" + nodes[n].kind + "]\nstatus: " + st +
      (msg ? "\nfeedback: " + msg : "\nfeedback: (none)");
    d.setAttribute("data-status", st);
  }
  function showSkills() {
    var body = $("skills").tBodies[0], rows = [], T = series.t, dt = T.length > 1 ? T[1] - T[0] : 0;
    D.skills.forEach(function (n, j) {
      var sk = skillActive[j];
      if (sk.first < 0 || sk.first > cur) return;
      var end = sk.done >= 0 && sk.done <= cur ? sk.done : cur, st = STATUS[ticks[cur].s[n]];
      if (st === "INVALID") st = STATUS[ticks[end].s[n]];
      rows.push([sk.first, nodes[n].label, st, T[sk.first] - dt, T[end] - T[sk.first] + dt, end - sk.first + 1]);
    });
    rows.sort(function (a, b) { return a[0] - b[0]; });
    body.textContent = "";
    rows.forEach(function (r) {
      var tr = el("tr", { "data-skill": r[1] }, body);
      el("td", {}, tr).textContent = r[1];
      var s = el("td", { "class": "st-" + (r[2] === "INVALID" ? "" : r[2][0]) }, tr);
      s.textContent = r[2];
      el("td", {}, tr).textContent = fmt(r[3], 2);
      el("td", {}, tr).textContent = fmt(r[4], 2);
      el("td", {}, tr).textContent = r[5];
    });
  }
  function showRecord() {
    var body = $("record").tBodies[0], rec = D.record;
    body.textContent = "";
    if (!rec) {
      el("td", { colspan: 2 }, el("tr", {}, body)).textContent = D.live ?
        "(arrives when the episode ends)" : "(this log holds no episode record)";
      return;
    }
    Object.keys(rec).forEach(function (k) {
      var tr = el("tr", { "data-key": k }, body), v = rec[k], td;
      el("td", {}, tr).textContent = k;
      td = el("td", {}, tr);
      if (typeof v !== "object" || v === null) { td.textContent = String(v); return; }
      var text = JSON.stringify(v), d = el("details", {}, td);  /* nested: folded, one line */
      el("summary", {}, d).textContent = text.length > 70 ? text.slice(0, 67) + "..." : text;
      el("pre", {}, d).textContent = JSON.stringify(v, null, 1);
    });
  }

  /* ---- the selected tick --------------------------------------------------------------- */
  function setTick(k) {
    if (!ticks.length) { cur = -1; render(); return; }
    cur = Math.max(0, Math.min(ticks.length - 1, k | 0));
    follow = cur === ticks.length - 1;
    render();
  }
  function render() {
    if (cur < 0) {
      $("tickinfo").textContent = D.live ? "waiting for the first tick..." : "the log holds no ticks";
      return;
    }
    var c = ticks[cur], s = c.s, tp = tip(s);
    $("scrub").max = ticks.length - 1;
    $("scrub").value = cur;
    $("tickinfo").textContent = "tick " + c.k + " / " + ticks[ticks.length - 1].k + "   t = " +
      fmt(c.t, 3) + " s   root " + STATUS[c.r];
    document.body.setAttribute("data-tick", c.k);
    for (var i = 0; i < els.length; i++) {
      var cls = "node st-" + (s[i] === "-" ? "" : s[i]) + (i === tp ? " tip" : "") + (i === sel ? " sel" : "");
      if (els[i].getAttribute("class") !== cls) {
        els[i].setAttribute("class", cls);
        els[i].setAttribute("data-status", STATUS[s[i]]);
      }
    }
    $("leafname").textContent = nodes[tp].label + " (" + STATUS[s[tp]] + ")";
    $("leafname").setAttribute("data-key", nodes[tp].key);
    $("leaffb").textContent = feedbackAt(tp, cur);
    showDetail();
    showSkills();
    placeCursors();
  }

  /* ---- playback and live updates ------------------------------------------------------- */
  function play(on) {
    if (timer) { clearInterval(timer); timer = null; }
    $("play").innerHTML = on ? "&#10074;&#10074;" : "&#9654;";
    if (!on) return;
    if (cur >= ticks.length - 1) setTick(0);
    var last = performance.now();
    timer = setInterval(function () {
      var now = performance.now(), target = series.t[cur] + (now - last) / 1000 * (+$("speed").value);
      last = now;
      var k = cur;
      while (k < ticks.length - 1 && series.t[k + 1] <= target) k++;
      if (k === cur && k < ticks.length - 1 && series.t[k + 1] - series.t[k] > 1) k++;
      setTick(k);
      if (cur >= ticks.length - 1) play(false);
    }, 40);
  }
  function connect() {
    var conn = $("conn");
    source = new EventSource("events");
    source.onopen = function () { conn.textContent = "live: connected"; };
    source.onmessage = function (e) {  /* a list of the ticks since the last event */
      try {
        var got = JSON.parse(e.data);
        (Array.isArray(got) ? got : [got]).forEach(addTick);
      } catch (err) { fail("live data could not be read: " + err.message); return; }
      if (!dirty) { dirty = true; setTimeout(flush, 250); }  /* redraw at most 4 times a second */
    };
    source.addEventListener("end", function (e) {
      source.close();
      try { D.record = JSON.parse(e.data); } catch (err) { D.record = null; }
      conn.textContent = "live: episode ended";
      document.body.setAttribute("data-live", "ended");
      showRecord();
      flush();
    });
    source.onerror = function () {
      if (document.body.getAttribute("data-live") !== "ended") conn.textContent = "live: disconnected, retrying";
    };
  }
  function flush() {
    dirty = false;
    drawPlots();
    if (follow || cur < 0) setTick(ticks.length - 1); else render();
  }

  /* ---- start --------------------------------------------------------------------------- */
  function init() {
    try {
      D = JSON.parse($("bt-data").textContent);
    } catch (err) {
      fail("This page's data could not be read: " + err.message);
      return;
    }
    if (!D || D.error) { fail(D ? D.error : "This page holds no data."); return; }
    if (!D.layout || !Array.isArray(D.layout.nodes) || !D.layout.nodes.length) {
      fail("This page's data has no tree to draw.");
      return;
    }
    nodes = D.layout.nodes;
    D.skills = D.skills || [];
    fb = nodes.map(function () { return []; });
    skillActive = D.skills.map(function () { return { first: -1, done: -1 }; });
    $("source").textContent = (D.live ? "live" : D.source || "") +
      (D.complete === false && !D.live ? "  (incomplete)" : "");
    (D.notes || []).forEach(function (n) { el("div", {}, $("notes")).textContent = n; });
    drawTree();
    buildPlots();
    (D.ticks || []).forEach(addTick);
    drawPlots();
    showRecord();
    $("scrub").addEventListener("input", function () { setTick(+$("scrub").value); });
    $("play").addEventListener("click", function () { play(!timer); });
    document.addEventListener("keydown", function (e) {
      if (e.target.tagName === "INPUT" && e.target.type !== "range") return;
      if (e.key === " ") { e.preventDefault(); play(!timer); }
      if (e.key === "ArrowRight" && e.target.type !== "range") setTick(cur + 1);
      if (e.key === "ArrowLeft" && e.target.type !== "range") setTick(cur - 1);
    });
    window.addEventListener("resize", function () { drawPlots(); placeCursors(); });
    setTick(D.live ? ticks.length - 1 : 0);
    if (D.live) connect();
    document.body.setAttribute("data-state", "ready");
  }
  window.addEventListener("error", function (e) { fail("The monitor stopped: " + e.message); });
  window.btMonitor = {
    tick: function () { return cur; }, count: function () { return ticks.length; }, setTick: setTick
  };
  try { init(); } catch (err) { fail("The monitor could not draw this log: " + err.message); }
})();
