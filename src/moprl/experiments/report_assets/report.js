// moprl report: draws the embedded document (format moprl-report, version 1).
// Plain JavaScript, no libraries, no network.
(function () {
  "use strict";
  var doc = JSON.parse(document.getElementById("moprl-data").textContent);
  var NS = "http://www.w3.org/2000/svg";
  var CELL = 24;
  var world = doc.world;          // a grid world, or null for another domain
  var scene = doc.scene || null;  // what such a domain draws (the rooms), or null
  var S = 12;                     // pixels per scene unit
  var subtasks = {};
  doc.subtasks.forEach(function (s) { subtasks[s.name] = s; });
  var state = { task: 0, rank: null, frame: 0, timer: null };
  var COLORS = { "tab:blue": "#0072B2", "tab:orange": "#E69F00", "tab:green": "#009E73",
    "tab:red": "#D55E00", "tab:purple": "#CC79A7", "green": "#009E73", "purple": "#CC79A7",
    "orange": "#E69F00", "red": "#D55E00", "blue": "#0072B2", "yellow": "#F0E442" };
  var ROOM_TINTS = ["#fbfaf5", "#f3f7fb", "#f7f3f8", "#f2f8f5", "#fbf6ef", "#f4f4f4"];

  function el(tag, attrs, parent, text) {
    var node = document.createElementNS(NS, tag);
    Object.keys(attrs || {}).forEach(function (k) { node.setAttribute(k, attrs[k]); });
    if (text !== undefined) { node.textContent = text; }
    if (parent) { parent.appendChild(node); }
    return node;
  }
  function html(tag, text, parent) {
    var node = document.createElement(tag);
    if (text !== undefined && text !== null) { node.textContent = text; }
    if (parent) { parent.appendChild(node); }
    return node;
  }
  function fmt(x, digits) {
    return (x === null || x === undefined) ? "\u2013" : Number(x).toFixed(digits);
  }
  function clear(node) { while (node.firstChild) { node.removeChild(node.firstChild); } }
  function task() { return doc.tasks[state.task]; }
  function simulated(rank) { return task().simulated[String(rank)] || null; }
  function pathOf(rank) { return task().front[rank - 1]; }

  // ---------------------------------------------------------------- tasks
  var nav = document.getElementById("tasks");
  doc.tasks.forEach(function (t, i) {
    var b = html("button", t.task, nav);
    b.type = "button";
    b.setAttribute("role", "tab");
    b.setAttribute("aria-selected", i === 0 ? "true" : "false");
    b.addEventListener("click", function () { selectTask(i); });
  });

  // ---------------------------------------------------------------- front
  var front = document.getElementById("front");
  var W = 440, H = 300, M = { l: 52, r: 14, t: 12, b: 40 };
  var points = {};

  function drawFront() {
    clear(front);
    points = {};
    var t = task();
    var legend = document.getElementById("front-legend");
    if (!t.satisfiable || t.front.length === 0) {
      el("text", { x: 20, y: 40, "class": "unsat" }, front,
         "No subtask sequence satisfies this task.");
      legend.textContent = t.explanation || "";
      return;
    }
    var xs = t.front.map(function (p) { return p.cost; });
    var ys = t.front.map(function (p) { return p.success; });
    var x0 = Math.min.apply(null, xs), x1 = Math.max.apply(null, xs);
    var y0 = Math.min.apply(null, ys), y1 = Math.max.apply(null, ys);
    var px = (x1 - x0) * 0.08 || 1, py = (y1 - y0) * 0.08 || 0.01;
    x0 -= px; x1 += px; y0 = Math.max(0, y0 - py); y1 = Math.min(1, y1 + py);
    if (y1 <= y0) { y1 = y0 + 0.01; }
    function sx(v) { return M.l + (v - x0) / (x1 - x0) * (W - M.l - M.r); }
    function sy(v) { return H - M.b - (v - y0) / (y1 - y0) * (H - M.t - M.b); }
    var axis = el("g", { "class": "axis" }, front);
    el("line", { x1: M.l, y1: H - M.b, x2: W - M.r, y2: H - M.b }, axis);
    el("line", { x1: M.l, y1: M.t, x2: M.l, y2: H - M.b }, axis);
    for (var k = 0; k <= 4; k++) {
      var cx = x0 + (x1 - x0) * k / 4, cy = y0 + (y1 - y0) * k / 4;
      el("text", { x: sx(cx), y: H - M.b + 14, "text-anchor": "middle" }, axis, cx.toFixed(1));
      el("text", { x: M.l - 6, y: sy(cy) + 4, "text-anchor": "end" }, axis, cy.toFixed(3));
    }
    el("text", { x: (M.l + W - M.r) / 2, y: H - 6, "text-anchor": "middle" }, axis,
       "expected cost (steps)");
    el("text", { x: 12, y: (M.t + H - M.b) / 2, "text-anchor": "middle",
                 transform: "rotate(-90 12 " + ((M.t + H - M.b) / 2) + ")" }, axis,
       "success probability");
    var order = t.front.slice().sort(function (a, b) { return a.cost - b.cost; });
    var d = order.map(function (p, i) {
      return (i ? "L" : "M") + sx(p.cost).toFixed(1) + "," + sy(p.success).toFixed(1);
    }).join(" ");
    el("path", { d: d, fill: "none", stroke: "#9aa9b8", "stroke-width": 1 }, front);
    var layer = el("g", {}, front);
    t.front.forEach(function (p) {
      var sim = simulated(p.rank);
      var g = el("g", { "class": "point", tabindex: "0", role: "button",
        "data-rank": p.rank, "aria-pressed": "false",
        "aria-label": "path " + p.rank + ": success " + p.success.toFixed(3) + ", cost " +
          p.cost.toFixed(1) + ", " + p.subtasks.length + " subtasks" +
          (p.choice ? ", " + p.choice : "") + (sim ? "" : ", not simulated") },
        layer);
      var x = sx(p.cost), y = sy(p.success);
      if (p.rank === t.picked) {
        el("path", { d: "M" + x + "," + (y - 10) + " l10,10 l-10,10 l-10,-10 z",
          fill: "none", stroke: "#E69F00", "stroke-width": 2.5 }, g);
      }
      el("circle", { "class": "ring", cx: x, cy: y, r: 9, fill: "transparent",
        stroke: "transparent" }, g);
      el("circle", { "class": "dot", cx: x, cy: y, r: 5,
        fill: sim ? "#0072B2" : "#ffffff", stroke: "#0072B2", "stroke-width": 2 }, g);
      el("title", {}, g, g.getAttribute("aria-label"));
      g.addEventListener("click", function () { select(p.rank, true); });
      g.addEventListener("keydown", function (ev) { onKey(ev, p.rank); });
      points[p.rank] = g;
    });
    legend.textContent = "\u25C6 orange: the picked (safest) path \u00B7 filled: simulated, " +
      "hollow: estimate only \u00B7 " + t.front.length + " Pareto-optimal paths";
  }

  function onKey(ev, rank) {
    var n = task().front.length, next = null;
    if (ev.key === "Enter" || ev.key === " ") { select(rank, true); ev.preventDefault(); return; }
    if (ev.key === "ArrowRight" || ev.key === "ArrowUp") { next = Math.min(n, rank + 1); }
    if (ev.key === "ArrowLeft" || ev.key === "ArrowDown") { next = Math.max(1, rank - 1); }
    if (ev.key === "Home") { next = 1; }
    if (ev.key === "End") { next = n; }
    if (next !== null) { ev.preventDefault(); points[next].focus(); select(next, true); }
  }

  // ---------------------------------------------------------------- map
  var map = document.getElementById("map");
  if (world) {
    map.setAttribute("viewBox", "0 0 " + world.width * CELL + " " + world.height * CELL);
  } else if (scene) {
    map.setAttribute("viewBox", "0 0 " + scene.width * S + " " + scene.height * S);
  } else {
    map.setAttribute("viewBox", "0 0 440 300");
  }
  var pathLayer, agentLayer;

  function layers() {
    var defs = el("defs", {}, map);
    var marker = el("marker", { id: "arrow", viewBox: "0 0 10 10", refX: 8, refY: 5,
      markerWidth: 5, markerHeight: 5, orient: "auto-start-reverse" }, defs);
    el("path", { d: "M0,0 L10,5 L0,10 z", fill: "#009E73" }, marker);
    pathLayer = el("g", { id: "map-path" }, map);
    agentLayer = el("g", { id: "map-agents" }, map);
  }

  function drawScene() {
    var base = el("g", { id: "map-base" }, map);
    el("rect", { x: 0, y: 0, width: scene.width * S, height: scene.height * S,
      fill: "#4a4a4a" }, base);
    scene.shapes.forEach(function (sh) {
      var fill = sh.kind === "region" ? "#F0E442" : "#fbfaf5";
      el("rect", { "class": sh.kind, x: sh.x * S, y: sh.y * S, width: sh.w * S,
        height: sh.h * S, fill: fill, opacity: sh.kind === "region" ? 0.6 : 1 }, base);
      if (sh.label) {
        el("text", { x: (sh.x + sh.w / 2) * S, y: (sh.y + sh.h / 2) * S + 4,
          "text-anchor": "middle", "font-size": 11, fill: "#1b1b1b" }, base, sh.label);
      }
    });
    layers();
  }

  function drawWorld() {
    if (!world) {
      if (scene) { drawScene(); } else { layers(); }
      return;
    }
    var base = el("g", { id: "map-base" }, map);
    for (var y = 0; y < world.height; y++) {
      for (var x = 0; x < world.width; x++) {
        var wall = world.walls[y][x] === "#";
        var room = world.rooms[y][x];
        var fill = wall ? "#4a4a4a" : room >= 0 ? ROOM_TINTS[room % ROOM_TINTS.length] : "#ffffff";
        el("rect", { x: x * CELL, y: y * CELL, width: CELL, height: CELL, fill: fill,
          stroke: wall ? "#4a4a4a" : "#e2e2e2", "stroke-width": 0.5 }, base);
      }
    }
    world.doors.forEach(function (c) {
      el("rect", { x: c[0] * CELL + 2, y: c[1] * CELL + 2, width: CELL - 4, height: CELL - 4,
        fill: "#ffffff", stroke: "#8a8a8a", "stroke-dasharray": "3 2" }, base);
    });
    world.labelled.forEach(function (c) {
      var col = COLORS[c.color] || c.color;
      if (col) {
        el("rect", { x: c.cell[0] * CELL + 1, y: c.cell[1] * CELL + 1, width: CELL - 2,
          height: CELL - 2, fill: col, opacity: 0.45 }, base);
      }
      el("text", { x: c.cell[0] * CELL + CELL / 2, y: c.cell[1] * CELL + CELL / 2 + 4,
        "text-anchor": "middle", "font-size": c.labels.join(",").length > 3 ? 7 : 9,
        fill: "#1b1b1b" }, base, c.labels.join(","));
    });
    layers();
  }

  function point(q) { return (q[0] * S) + "," + (q[1] * S); }

  function drawDomainPath(p) {
    if (scene) {
      p.subtasks.forEach(function (name, i) {
        var s = subtasks[name];
        if (!s || s.route.length < 2) { return; }
        el("polyline", { points: s.route.map(point).join(" "), fill: "none",
          stroke: "#009E73", "stroke-width": 3, "stroke-linejoin": "round",
          "marker-end": "url(#arrow)", "data-subtask": name }, pathLayer);
        el("circle", { cx: s.route[0][0] * S, cy: s.route[0][1] * S, r: 8, fill: "#ffffff",
          stroke: "#009E73", "stroke-width": 1.5 }, pathLayer);
        el("text", { x: s.route[0][0] * S, y: s.route[0][1] * S + 3.5, "text-anchor": "middle",
          "font-size": 9, fill: "#1b1b1b" }, pathLayer, String(i + 1));
      });
      return;
    }
    // no picture of the domain: the path as a chain of its regions
    var n = p.subtasks.length, gap = Math.min(60, 280 / Math.max(n, 1));
    p.subtasks.forEach(function (name, i) {
      var s = subtasks[name] || { start: "?", goal: "?" };
      var y = 14 + i * gap;
      el("polyline", { points: "60," + (y + 6) + " 60," + (y + gap - 8), fill: "none",
        stroke: "#009E73", "stroke-width": 3, "marker-end": "url(#arrow)",
        "data-subtask": name }, pathLayer);
      el("text", { x: 74, y: y + gap / 2 + 2, "font-size": 11, fill: "#1b1b1b" }, pathLayer,
        (i + 1) + ". " + name);
      el("text", { x: 52, y: y + 2, "text-anchor": "end", "font-size": 10, fill: "#555" },
        pathLayer, s.start);
      if (i === n - 1) {
        el("text", { x: 52, y: y + gap - 2, "text-anchor": "end", "font-size": 10,
          fill: "#555" }, pathLayer, s.goal);
      }
    });
  }

  function centre(c) { return (c[0] * CELL + CELL / 2) + "," + (c[1] * CELL + CELL / 2); }

  function drawPath(rank) {
    clear(pathLayer);
    pathLayer.setAttribute("data-rank", rank === null ? "" : String(rank));
    if (rank === null) { return; }
    var p = pathOf(rank);
    if (!world) { drawDomainPath(p); return; }
    p.subtasks.forEach(function (name, i) {
      var s = subtasks[name];
      if (!s) { return; }
      el("rect", { x: s.area[0] * CELL, y: s.area[1] * CELL, width: s.area[2] * CELL,
        height: s.area[3] * CELL, fill: "#56B4E9", "fill-opacity": 0.06, stroke: "#56B4E9",
        "stroke-width": 1.5, "stroke-dasharray": "6 4", "data-subtask": name }, pathLayer);
    });
    p.subtasks.forEach(function (name, i) {
      var s = subtasks[name];
      if (!s) { return; }
      el("polyline", { points: s.route.map(centre).join(" "), fill: "none", stroke: "#009E73",
        "stroke-width": 3, "stroke-linejoin": "round", "marker-end": "url(#arrow)",
        "data-subtask": name }, pathLayer);
      el("circle", { cx: s.start[0] * CELL + CELL / 2, cy: s.start[1] * CELL + CELL / 2, r: 7,
        fill: "#ffffff", stroke: "#009E73", "stroke-width": 1.5 }, pathLayer);
      el("text", { x: s.start[0] * CELL + CELL / 2, y: s.start[1] * CELL + CELL / 2 + 3.5,
        "text-anchor": "middle", "font-size": 9, fill: "#1b1b1b" }, pathLayer, String(i + 1));
    });
  }

  // ---------------------------------------------------------------- episode player
  var play = document.getElementById("play");
  var slider = document.getElementById("frame");
  var label = document.getElementById("frame-label");
  var note = document.getElementById("episode-note");

  function episode() {
    var sim = state.rank === null ? null : simulated(state.rank);
    return sim ? sim.episode : null;
  }
  function stop() {
    if (state.timer !== null) { clearInterval(state.timer); state.timer = null; }
    play.innerHTML = "&#9654; Play";
    play.setAttribute("aria-label", "play the episode");
  }
  function showFrame(i) {
    var ep = episode();
    clear(agentLayer);
    if (!ep || ep.frames.length === 0) { label.textContent = "step 0 / 0"; return; }
    state.frame = Math.max(0, Math.min(i, ep.frames.length - 1));
    slider.value = String(state.frame);
    var f = ep.frames[state.frame];
    var letter = "{" + (f.letters || []).join(", ") + "}";
    if (!world) {
      if (f.point) {
        el("circle", { "class": "agent", cx: f.point[0] * S, cy: f.point[1] * S, r: 6,
          fill: "#0072B2", stroke: "#ffffff", "stroke-width": 1.5 }, agentLayer);
      } else if (!scene) {
        el("text", { "class": "agent", x: 420, y: 292, "text-anchor": "end",
          "font-size": 12, fill: "#0072B2" }, agentLayer, letter);
      }
      label.textContent = "step " + state.frame + " / " + (ep.frames.length - 1) + ": " +
        letter;
      return;
    }
    f.obstacles.forEach(function (o) {
      el("rect", { "class": "obstacle", x: o[0] * CELL + 4, y: o[1] * CELL + 4,
        width: CELL - 8, height: CELL - 8, fill: "#D55E00" }, agentLayer);
    });
    el("circle", { "class": "agent", cx: f.agent[0] * CELL + CELL / 2,
      cy: f.agent[1] * CELL + CELL / 2, r: CELL / 2 - 4, fill: "#0072B2", stroke: "#ffffff",
      "stroke-width": 1.5 }, agentLayer);
    label.textContent = "step " + state.frame + " / " + (ep.frames.length - 1);
  }
  function trace(frames) {  // the letters as runs: {a} x3, {} x2, ...
    var runs = [];
    frames.forEach(function (f) {
      var key = "{" + (f.letters || []).join(", ") + "}";
      if (runs.length && runs[runs.length - 1][0] === key) { runs[runs.length - 1][1] += 1; }
      else { runs.push([key, 1]); }
    });
    var text = runs.slice(0, 24).map(function (r) {
      return r[1] > 1 ? r[0] + " \u00D7" + r[1] : r[0]; }).join(" \u2192 ");
    return runs.length > 24 ? text + " \u2026" : text;
  }
  function resetPlayer() {
    stop();
    var ep = episode();
    var frames = ep ? ep.frames.length : 0;
    slider.max = String(Math.max(0, frames - 1));
    slider.disabled = frames === 0;
    play.disabled = frames === 0;
    if (!ep) {
      note.textContent = state.rank === null ? "" :
        "This path was not simulated: its point shows the plan's estimate only.";
    } else {
      note.textContent = "Episode 0 of the simulation: " + (ep.success ? "completed the task" :
        "failed (" + (ep.cause || "unknown") + ")") + " in " + ep.steps + " steps. " +
        (world ? "Blue: the agent; vermillion: moving obstacles." :
          (scene ? "Blue: the agent. " : "") + "Letters read: " + trace(ep.frames) + ".");
    }
    showFrame(0);
  }
  play.addEventListener("click", function () {
    var ep = episode();
    if (!ep) { return; }
    if (state.timer !== null) { stop(); return; }
    if (state.frame >= ep.frames.length - 1) { showFrame(0); }
    play.innerHTML = "&#10074;&#10074; Pause";
    play.setAttribute("aria-label", "pause the episode");
    state.timer = setInterval(function () {
      if (state.frame >= ep.frames.length - 1) { stop(); return; }
      showFrame(state.frame + 1);
    }, 120);
  });
  slider.addEventListener("input", function () { stop(); showFrame(Number(slider.value)); });

  // ---------------------------------------------------------------- plan panel
  function row(tbody, head, value) {
    var tr = html("tr", null, tbody);
    var th = html("th", head, tr);
    th.scope = "row";
    html("td", value, tr);
  }
  function drawPlan(rank) {
    var pathText = document.getElementById("plan-path");
    var g = document.querySelector("#guarantees tbody");
    var tb = document.querySelector("#subtask-table tbody");
    clear(g); clear(tb);
    if (rank === null) { pathText.textContent = ""; return; }
    var p = pathOf(rank);
    pathText.textContent = "Path " + rank + (p.choice ? " (" + p.choice + ")" : "") + ": " +
      p.subtasks.join(" \u2192 ");
    var sim = simulated(rank);
    row(g, "estimated", "success " + fmt(p.success, 3) + ", cost " + fmt(p.cost, 1));
    if (!sim) {  // the same rows, so selecting a point moves nothing
      row(g, "measured", "not simulated");
      ["Clopper-Pearson 95%", "Hoeffding", "cost bound", "failures"].forEach(function (k) {
        row(g, k, "\u2013");
      });
    } else {
      var r = sim.report, m = r.measured, cp = r.clopper_pearson, h = r.hoeffding,
        cb = r.cost_bound;
      row(g, "measured", "success " + fmt(m.success, 3) + " (" + m.successes + " of " +
        m.episodes + "), cost " + fmt(m.cost, 1));
      row(g, "Clopper-Pearson " + Math.round(cp.confidence * 100) + "%",
        "[" + fmt(cp.low, 3) + ", " + fmt(cp.high, 3) + "]" +
        (r.estimate_inside_clopper_pearson ? ", the estimate inside" : ", the estimate outside"));
      row(g, "Hoeffding", "\u00B1" + fmt(h.epsilon, 2) + " at confidence " + fmt(h.confidence, 3));
      row(g, "cost bound", cb.upper === null || cb.upper === undefined ? "none" :
        "[" + cb.lower + ", " + fmt(cb.upper, 0) + "] at confidence " +
        fmt(1 - cb.delta, 3));
      var fails = Object.keys(m.failures).filter(function (k) { return m.failures[k] > 0; })
        .map(function (k) { return k + " " + m.failures[k]; });
      row(g, "failures", fails.length ? fails.join(", ") : "none");
    }
    p.subtasks.forEach(function (name, i) {
      var tr = html("tr", null, tb);
      tr.setAttribute("data-subtask", name);
      html("td", String(i + 1), tr);
      html("td", name, tr);
      var st = sim && sim.report.stages ? sim.report.stages[i] : null;
      html("td", st ? fmt(st.estimated, 3) :
        fmt(subtasks[name] ? subtasks[name].success : null, 3), tr);
      html("td", st ? fmt(st.measured, 3) : "\u2013", tr);
      html("td", st ? st.completed + " / " + st.started : "\u2013", tr);
      var here = sim ? sim.stage_failures[i] : {};
      var text = Object.keys(here).map(function (k) { return k + " " + here[k]; }).join(", ");
      html("td", sim ? (text || "none") : "\u2013", tr);
    });
  }

  // ---------------------------------------------------------------- info panel
  function drawInfo() {
    var dl = document.getElementById("info");
    clear(dl);
    var t = task(), s = doc.settings, run = doc.run;
    function item(k, v) { html("dt", k, dl); html("dd", v, dl); }
    item("task", t.task);
    item("automaton", t.automaton.states + " states over " + t.automaton.letters +
      " letters, " + t.automaton.class);
    item("front", t.front.length + " Pareto-optimal paths, " +
      Object.keys(t.simulated).length + " simulated");
    item("simulation", s.episodes + " episodes per path, seed " + s.seed + ", " +
      (s.conditioned ? "conditioned model" : "independent estimates"));
    if (world) {
      item("world", world.name + " (" + world.width + " x " + world.height + ", " +
        world.obstacles + " moving obstacles)");
    } else {
      item("domain", doc.domain.name + " (" + doc.domain.atoms.length + " atoms" +
        (doc.domain.source ? "; " + doc.domain.source.spec : "") + ")");
    }
    item("run", run.path + ": " + run.subtasks + " subtasks" +
      (run.settings.steps !== undefined ? ", " + run.settings.steps + " steps each" : "") +
      (run.settings.seed !== undefined ? ", seed " + run.settings.seed : "") +
      (run.learner.learner ? ", learner " + run.learner.learner : ""));
    item("versions", Object.keys(doc.versions).map(function (k) {
      return k + " " + doc.versions[k]; }).join(", "));
    if (doc.command) { item("command", doc.command); }
  }

  // ---------------------------------------------------------------- selection
  function select(rank, fromUser) {
    if (state.rank !== null && points[state.rank]) {
      points[state.rank].setAttribute("aria-pressed", "false");
      points[state.rank].querySelector(".ring").setAttribute("stroke", "transparent");
    }
    state.rank = rank;
    if (rank !== null && points[rank]) {
      points[rank].setAttribute("aria-pressed", "true");
      points[rank].querySelector(".ring").setAttribute("stroke", "#1b1b1b");
    }
    drawPath(rank);
    drawPlan(rank);
    resetPlayer();
    document.getElementById("app").setAttribute("data-selected", rank === null ? "" : rank);
  }
  function selectTask(i) {
    state.task = i;
    Array.prototype.forEach.call(nav.children, function (b, j) {
      b.setAttribute("aria-selected", j === i ? "true" : "false");
    });
    drawFront();
    drawInfo();
    select(task().satisfiable && task().front.length ? task().picked : null, false);
  }

  drawWorld();
  selectTask(0);
  window.moprlReport = { doc: doc, select: select, selectTask: selectTask, state: state };
}());
