/* mesocircuit viewer: draws the network (cytoscape.js, preset layout computed by the compiler) and,
   for the selected node, its circuit, memory patch (lag x source heat map), equations and counts,
   all from the JSON embedded in #mc-data. Contract for tests: #mesocircuit gets data-ready="1" and
   the realized counts; #mc-panel gets data-node and data-memory-cells of the selected node, and <body>
   data-selected-node. The page opens on the node #node=N names, else the most connected actuated node. */
(function () {
  "use strict";
  var root = document.getElementById("mesocircuit");
  var D = JSON.parse(document.getElementById("mc-data").textContent);
  var R = D.report;
  // edge-class colours: the DOT export's and the figures' table (graph/styles.py), passed in the data
  var C = D.edge_colors, BLACK = C.forward, RED = C.predictive_ifp, COMM = C.communicative_ifp;
  var SYM = { dhat: "\u03b4\u0302", w: "w", x: "x" }[D.signal] || "s";
  // output feedback (conventions section 9): signal s is beta_s (s < n_states) or the measurement y_(s - n_states)
  var OUTFB = D.method === "sls-output-feedback";
  // the IOP (u = Z^-1 Y y): signal s is the action u_s (s < n_inputs) or the measurement y_(s - n_inputs)
  var IOP = D.method === "iop-output-feedback", OF = OUTFB || IOP, NU = D.actuator_node.length;
  function isYSig(s) { return OUTFB ? s >= D.n_states : IOP && s >= NU; }
  function sigName(s) {
    if (IOP) return s < NU ? "u" + s : "y" + (s - NU);
    return !OUTFB ? SYM + s : s < D.n_states ? "\u03b2" + s : "y" + (s - D.n_states);
  }
  var MULTI = D.n_states !== D.n_nodes;   // some node owns several states (a swing grid's angle and frequency)
  function sigNode(s) {
    if (IOP) return s < NU ? D.actuator_node[s] : D.sensor_node[s - NU];
    return OUTFB && s >= D.n_states ? D.sensor_node[s - D.n_states] : D.state_node[s];
  }

  function el(tag, attrs, text) {
    var e = document.createElement(tag);
    if (attrs) for (var k in attrs) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    return e;
  }
  function fmt(v, digits) {
    if (v === null || v === undefined) return "n/a";
    if (typeof v !== "number") return String(v);
    return Math.abs(v) >= 1e4 || (Math.abs(v) < 1e-3 && v !== 0) ? v.toExponential(2) : v.toFixed(digits === undefined ? 4 : digits);
  }

  // ------------------------------------------------------------------ index the embedded data
  var N = D.n_nodes, L = D.links, G = null, P = null;
  var gainsAt = null, patchAt = null, linksIn = [], linksOut = [], i;
  for (i = 0; i < N; i++) { linksIn.push([]); linksOut.push([]); }
  for (i = 0; i < L.source.length; i++) { linksIn[L.target[i]].push(i); linksOut[L.source[i]].push(i); }
  function loadDetail() { // memory patches and gains: parsed the first time a node is opened
    if (G) return;
    var X = JSON.parse(document.getElementById("mc-detail").textContent);
    G = X.gains; P = X.patch; gainsAt = []; patchAt = [];
    // rows and sources come as steps from the entry before, the lag as k minus a constant (viewer/data.py)
    var r = 0, s = 0, g0;
    if (G.row_step) { G.row = G.row_step.map(function (d) { return (r += d); }); G.source = G.source_step.map(function (d) { return (s += d); }); }
    if (G.lag === undefined) { g0 = G.lag_is_k_minus; G.lag = G.k.map(function (k) { return k - g0; }); }
    for (var v = 0; v < N; v++) {
      var list = [];
      for (var g = G.start[v]; g < G.start[v + 1]; g++) list.push(g);
      gainsAt.push(list); patchAt.push([]);
    }
    for (var p = 0; p < P.node.length; p++) patchAt[P.node[p]].push(p);
  }
  var maxLinkGain = 0;
  for (i = 0; i < L.max_gain.length; i++) maxLinkGain = Math.max(maxLinkGain, L.max_gain[i]);

  // ------------------------------------------------------------------ the network
  var elements = [];
  for (i = 0; i < N; i++) {
    elements.push({ group: "nodes", data: { id: "n" + i, idx: i, label: D.nodes.label[i],
      act: D.nodes.actuated[i] }, position: { x: D.nodes.x[i], y: D.nodes.y[i] } });
  }
  // a path (chain) is drawn as a line: its links bend off it as arcs (j -> i and i -> j on opposite sides),
  // their height a share of the distance they span
  var PATH = D.layout === "path";
  for (i = 0; i < L.source.length; i++) {
    var w = maxLinkGain > 0 ? 1 + 5 * L.max_gain[i] / maxLinkGain : 1;
    var span = Math.abs(D.nodes.x[L.source[i]] - D.nodes.x[L.target[i]]) + Math.abs(D.nodes.y[L.source[i]] - D.nodes.y[L.target[i]]);
    elements.push({ group: "edges", data: { id: "l" + i, idx: i, source: "n" + L.source[i],
      target: "n" + L.target[i], ifp: L.ifp[i] ? 1 : 0, w: w, arc: PATH ? 0.22 * span : 0 } });
  }
  var nodeSize = Math.max(6, Math.min(28, 2600 / Math.max(N, 1)));
  // small networks: nodes and labels keep their size on screen (a label 12 px, outside its node's circle)
  var LABELS = N <= 64, FONT_PX = 12, NODE_PX = 24, GAP_PX = 3;
  var net = cytoscape({
    container: document.getElementById("mc-net"), elements: elements, layout: { name: "preset" },
    minZoom: 0.05, maxZoom: 8, boxSelectionEnabled: false, autounselectify: false,
    textureOnViewport: N > 500, hideEdgesOnViewport: N > 500,
    style: [
      { selector: "node", style: { width: nodeSize, height: nodeSize, "background-color": "#ffffff",
        "border-width": 1.5, "border-color": "#2b6e2b", label: LABELS ? "data(label)" : "",
        "font-size": Math.max(6, nodeSize * 0.55), "text-valign": "bottom", "text-halign": "center",
        "min-zoomed-font-size": 0, "text-background-color": "#ffffff", "text-background-opacity": 0.85,
        "text-background-padding": 1, color: "#1b1b1b" } },
      { selector: "node.lb-t", style: { "text-valign": "top", "text-halign": "center" } },
      { selector: "node.lb-r", style: { "text-valign": "center", "text-halign": "right" } },
      { selector: "node.lb-l", style: { "text-valign": "center", "text-halign": "left" } },
      { selector: "node[act = 1]", style: { "background-color": "#2b8a3e" } },
      { selector: "node:selected", style: { "border-width": 4, "border-color": "#1f5fbf" } },
      { selector: "edge", style: { width: "data(w)", "line-color": BLACK, "target-arrow-color": BLACK,
        "target-arrow-shape": N <= 200 ? "triangle" : "none", "curve-style": N <= 200 ? "bezier" : "haystack",
        "arrow-scale": 0.7, opacity: 0.8 } },
      { selector: "edge[arc != 0]", style: { "curve-style": "unbundled-bezier", "control-point-distances": "data(arc)",
        "control-point-weights": 0.5 } },
      { selector: "edge[ifp = 1]", style: { "line-color": COMM, "target-arrow-color": COMM, "line-style": "dashed" } },
      { selector: "edge.hl", style: { opacity: 1, "z-index": 9, "line-color": "#1f5fbf", "target-arrow-color": "#1f5fbf" } }
    ]
  });
  net.fit(undefined, 36);

  // label placement (small networks): below, above, right or left of the node, the first place that meets no
  // node's circle and no label placed before; sizes are in screen pixels, so the choice holds at any zoom
  var measure = document.createElement("canvas").getContext("2d");
  function placeLabels() {
    if (!LABELS) return;
    var z = net.zoom(), nodes = net.nodes(), pts = [], minD = Infinity, a, b;
    nodes.forEach(function (n) { pts.push(n.position()); });
    for (a = 0; a < pts.length; a++) for (b = a + 1; b < pts.length; b++)
      minD = Math.min(minD, Math.hypot(pts[a].x - pts[b].x, pts[a].y - pts[b].y) * z);
    NODE_PX = Math.max(12, Math.min(24, 0.6 * minD));
    measure.font = FONT_PX + "px " + getComputedStyle(root).fontFamily;
    var r = NODE_PX / 2 + 1, placed = [];
    function hits(box) {
      var k = 0;
      pts.forEach(function (p) {
        var cx = p.x * z, cy = p.y * z;
        var dx = Math.max(box[0] - cx, 0, cx - box[2]), dy = Math.max(box[1] - cy, 0, cy - box[3]);
        if (dx * dx + dy * dy < r * r) k++;
      });
      placed.forEach(function (q) { if (box[0] < q[2] && q[0] < box[2] && box[1] < q[3] && q[1] < box[3]) k++; });
      return k;
    }
    nodes.forEach(function (n, idx) {
      var p = pts[idx], x = p.x * z, y = p.y * z, w = measure.measureText(n.data("label")).width + 4, h = FONT_PX * 1.3 + 2;
      var d = NODE_PX / 2 + GAP_PX, best = null, bestHits = Infinity;
      [["lb-b", [x - w / 2, y + d, x + w / 2, y + d + h]], ["lb-t", [x - w / 2, y - d - h, x + w / 2, y - d]],
       ["lb-r", [x + d, y - h / 2, x + d + w, y + h / 2]], ["lb-l", [x - d - w, y - h / 2, x - d, y + h / 2]]].some(function (c) {
        var k = hits(c[1]);
        if (k < bestHits) { best = c; bestHits = k; }
        return k === 0;
      });
      n.removeClass("lb-b lb-t lb-r lb-l").addClass(best[0]);
      placed.push(best[1]);
    });
    scaleToZoom();
  }
  function scaleToZoom() {   // node and label sizes in screen pixels at the current zoom
    if (!LABELS) return;
    var z = net.zoom();
    net.batch(function () {
      net.nodes().forEach(function (n) {
        var c = n.hasClass("lb-t") ? [0, -GAP_PX] : n.hasClass("lb-r") ? [GAP_PX, 0] : n.hasClass("lb-l") ? [-GAP_PX, 0] : [0, GAP_PX];
        n.style({ width: NODE_PX / z, height: NODE_PX / z, "font-size": FONT_PX / z, "border-width": (n.selected() ? 4 : 1.5) / z,
          "text-margin-x": c[0] / z, "text-margin-y": c[1] / z, "text-background-padding": 1 / z });
      });
    });
  }
  placeLabels();
  net.on("zoom", scaleToZoom);

  var tip = document.getElementById("mc-tip");
  function linkText(j) {
    return "link " + L.source[j] + " \u2192 " + L.target[j] + (L.ifp[j] ? " (communicative IFP)" : OF ? " (sensor sharing)" : " (sensed data)") +
      "\nlatency " + L.latency[j] + " step" + (L.latency[j] === 1 ? "" : "s") + (OF ? "; signals " + L.states[j].map(sigName).join(", ") : "; states " + L.states[j].join(", ")) +
      "\ncarries " + (OF ? "them" : SYM) + " to " + L.gains[j] + " gain" + (L.gains[j] === 1 ? "" : "s") + ", largest |g| = " + fmt(L.max_gain[j]);
  }
  net.on("mouseover", "edge", function (e) {
    tip.textContent = linkText(e.target.data("idx"));
    tip.style.whiteSpace = "pre"; tip.style.display = "block";
  });
  net.on("mousemove", function (e) {
    if (tip.style.display === "block") {
      tip.style.left = (e.renderedPosition.x + 14) + "px"; tip.style.top = (e.renderedPosition.y + 10) + "px";
    }
  });
  net.on("mouseout", "edge", function () { tip.style.display = "none"; });
  net.on("tap", "node", function (e) { select(e.target.data("idx")); });
  net.on("tap", "edge", function (e) { select(L.source[e.target.data("idx")]); });

  // ------------------------------------------------------------------ the node panel
  var panel = document.getElementById("mc-panel");
  var circuit = null;

  function select(v) {
    v = Number(v);
    if (!(v >= 0 && v < N && Math.floor(v) === v)) {
      document.getElementById("mc-jump-msg").textContent = "no node " + v + " (nodes 0.." + (N - 1) + ")";
      return;
    }
    document.getElementById("mc-jump-msg").textContent = "";
    loadDetail();
    net.$(":selected").unselect(); net.$("edge.hl").removeClass("hl");
    var n = net.getElementById("n" + v); n.select(); n.connectedEdges().addClass("hl");
    panel.setAttribute("data-node", String(v));
    document.body.setAttribute("data-selected-node", String(v));
    scaleToZoom();
    panel.setAttribute("data-memory-cells", String(D.nodes.cells[v]));
    document.getElementById("mc-node-title").textContent = "node " + v +
      (D.nodes.label[v] !== String(v) ? " (" + D.nodes.label[v] + ")" : "") +
      (D.nodes.actuated[v] ? ", actuated" : ", not actuated");
    drawCounts(v); drawHeat(v); drawEquations(v); drawCircuit(v);
  }

  function drawCounts(v) {
    var t = document.getElementById("mc-counts"); t.textContent = "";
    var rows = [["states", D.nodes.states[v].join(", ") || "none"],
      ["actuators", D.nodes.actuators[v].join(", ") || "none"],
      ["forward path", D.nodes.forward[v] ? "yes" : "no"],
      ["predictive IFP", D.nodes.predictive[v] ? "yes" : "no"],
      ["communicative IFPs in", D.nodes.communicative_in[v] + " (from nodes " +
        linksIn[v].filter(function (j) { return L.ifp[j] && L.gains[j]; }).map(function (j) { return L.source[j]; }).join(", ") + ")"],
      ["sensor-sharing links in", String(D.nodes.sharing_in[v])],
      OF ? ["sensors", D.nodes.sensors[v].join(", ") || "none"] : null,
      ["links out", linksOut[v].map(function (j) { return L.target[j]; }).filter(function (t, i, all) { return all.indexOf(t) === i; }).join(", ") || "none"],
      ["memory cells", String(D.nodes.cells[v])], ["gains", String(gainsAt[v].length)]];
    rows.filter(Boolean).forEach(function (r) { var tr = el("tr"); tr.appendChild(el("td", null, r[0])); tr.appendChild(el("td", null, r[1])); t.appendChild(tr); });
  }

  function nodeSources(v) { // source states the node holds or reads, sorted
    var set = {}, out = [];
    patchAt[v].forEach(function (p) { set[P.source[p]] = 1; });
    gainsAt[v].forEach(function (g) { if (G.source[g] >= 0) set[G.source[g]] = 1; });
    for (var s in set) out.push(Number(s));
    return out.sort(function (a, b) { return a - b; });
  }

  function drawHeat(v) {
    var canvas = document.getElementById("mc-heat"), srcs = nodeSources(v), maxLag = 0;
    var held = {}, read = {};
    patchAt[v].forEach(function (p) {
      P.held[p].forEach(function (run) { for (var l = run[0]; l <= run[1]; l++) { held[P.source[p] + ":" + l] = 1; maxLag = Math.max(maxLag, l); } });
    });
    gainsAt[v].forEach(function (g) { read[G.source[g] + ":" + G.lag[g]] = 1; maxLag = Math.max(maxLag, G.lag[g]); });
    var cw = 16, ch = 16, left = 64, top = 18;
    canvas.width = left + (maxLag + 1) * cw + 4; canvas.height = top + srcs.length * ch + 4;
    var c = canvas.getContext("2d");
    c.fillStyle = "#fff"; c.fillRect(0, 0, canvas.width, canvas.height);
    c.font = "11px sans-serif"; c.fillStyle = "#333";
    for (var l = 0; l <= maxLag; l++) if (l % 2 === 0 || maxLag < 12) c.fillText(String(l), left + l * cw + 3, 12);
    srcs.forEach(function (s, r) {
      c.fillStyle = "#333"; c.fillText((OF ? sigName(s) : "x" + s) + " @n" + sigNode(s), 2, top + r * ch + 12);
      for (var l = 0; l <= maxLag; l++) {
        var k = s + ":" + l, h = held[k], rd = read[k];
        c.fillStyle = h && rd ? "#d62728" : h ? "#f4a6a6" : rd ? "#6b6b6b" : "#f2f2f2";
        c.fillRect(left + l * cw + 1, top + r * ch + 1, cw - 2, ch - 2);
      }
    });
    document.getElementById("mc-heat-note").textContent = srcs.length + " source state(s) \u00d7 lags 0.." + maxLag +
      ": dark red = cell held and read by a gain, pink = held only (passes the value on), grey = read at the arrival lag (no cell)";
  }

  function term(g, sign0) {   // sign0: the summer's sign of every term, or per gain (a function)
    var lag = G.lag[g], t = lag === 0 ? "t" : "t\u2212" + lag;
    var v = (typeof sign0 === "function" ? sign0(g) : sign0 || 1) * G.value[g], sign = v < 0 ? " \u2212 " : " + ";
    return { sign: sign, text: fmt(Math.abs(v)) + "\u00b7" + sigName(G.source[g]) + "(" + t + ")" };
  }
  function sum(lhs, list, sign0) {
    if (!list.length) return lhs + " = 0";
    var s = lhs + " =";
    list.forEach(function (g, n) { var tm = term(g, sign0); s += (n === 0 ? (tm.sign === " \u2212 " ? " \u2212" : "") + " " : tm.sign) + tm.text; });
    return s;
  }
  function drawEquations(v) {
    var lines = [], byRow = {};
    gainsAt[v].forEach(function (g) { var key = G.letter[g] + G.row[g]; (byRow[key] = byRow[key] || []).push(g); });
    if (OUTFB) {   // beta_i(t) = -R beta - N y (the gains hold R, N; the summer subtracts), u = M beta + L y
      D.nodes.states[v].forEach(function (s) {
        lines.push(sum("\u03b2" + s + "(t)", (byRow["R" + s] || []).concat(byRow["N" + s] || []), -1));
      });
      D.nodes.actuators[v].forEach(function (p) { lines.push(sum("u" + p + "(t)", (byRow["M" + p] || []).concat(byRow["L" + p] || []))); });
      document.getElementById("mc-equations").textContent = lines.join("\n") || "(this node computes nothing)";
      return;
    }
    if (IOP) {   // u_p(t) = sum Y(k) y(t-k) - sum Z(k) u(t-k) (the gains hold Y, Z; the summer subtracts Z)
      D.nodes.actuators[v].forEach(function (p) {
        lines.push(sum("u" + p + "(t)", (byRow["Y" + p] || []).concat(byRow["Z" + p] || []),
          function (g) { return G.letter[g] === "Z" ? -1 : 1; }));
      });
      document.getElementById("mc-equations").textContent = lines.join("\n") || "(this node computes nothing)";
      return;
    }
    if (D.method === "sls") {
      D.nodes.states[v].forEach(function (s) {
        lines.push(SYM + s + "(t) = x" + s + "(t) \u2212 x\u0302" + s + "(t)");
        lines.push(sum("x\u0302" + s + "(t)", byRow["R" + s] || []));
      });
    }
    D.nodes.actuators[v].forEach(function (p) { lines.push(sum("u" + p + "(t)", (byRow["M" + p] || []).concat(byRow["K" + p] || []))); });
    document.getElementById("mc-equations").textContent = lines.join("\n") || "(this node computes nothing)";
  }

  function drawCircuit(v) {
    var srcs = nodeSources(v), els = [], DX = 70, DY = 92, maxLag = 0, seen = {};
    function add(id, label, x, y, cls) { if (!seen[id]) { seen[id] = 1; els.push({ group: "nodes", data: { id: id, label: label }, position: { x: x, y: y }, classes: cls }); } }
    function wire(a, b, cls) { els.push({ group: "edges", data: { id: "e" + els.length, source: a, target: b }, classes: cls }); }
    gainsAt[v].forEach(function (g) { maxLag = Math.max(maxLag, G.lag[g]); });
    patchAt[v].forEach(function (p) { P.held[p].forEach(function (run) { maxLag = Math.max(maxLag, run[1]); }); });
    var latencyOf = {}, heldOf = {};
    patchAt[v].forEach(function (p) { latencyOf[P.source[p]] = P.latency[p]; heldOf[P.source[p]] = P.held[p]; });
    var outX = (maxLag + 2) * DX;
    srcs.forEach(function (s, r) {
      var y = r * DY, own = sigNode(s) === v, lat = latencyOf[s] || 0, ifpIn = false, isY = isYSig(s);
      linksIn[v].forEach(function (j) { if (L.states[j].indexOf(s) >= 0 && L.ifp[j]) ifpIn = true; });
      var head = "h" + s;
      // in a multi-state circuit every remote line names its state (two lines from one node read apart)
      add(head, own ? (OF ? sigName(s) : (D.signal === "dhat" ? "\u03b4\u0302" : D.signal) + s) : (isY || MULTI || IOP ? sigName(s) + " " : "") + "from n" + sigNode(s) + " (\u03bb=" + lat + ")",
        lat * DX - DX, y, own ? "summer" : isY ? "sharing" : "link");
      var prev = head, prevLag = lat;
      (heldOf[s] || []).forEach(function (run) {
        for (var l = run[0]; l <= run[1]; l++) { var id = "c" + s + "_" + l; add(id, "z\u207b\u00b9", l * DX, y, "cell"); wire(prev, id, (ifpIn || own) && !isY ? "ifp" : ""); prev = id; prevLag = l; }
      });
    });
    // one box per (source state, summer): the gains reading that delay line (each in its tooltip)
    var bundles = {}, bundleOrder = [];
    gainsAt[v].forEach(function (g) {
      var s = G.source[g], pred = G.letter[g] === "R" || G.letter[g] === "Z", toState = G.letter[g] === "R" || G.letter[g] === "N";
      var out = (toState ? "xh" : "u") + G.row[g], key = s + ">" + out;
      if (!bundles[key]) { bundles[key] = { s: s, out: out, row: G.row[g], pred: pred, toState: toState, letter: G.letter[g], gains: [] }; bundleOrder.push(key); }
      bundles[key].gains.push(g);
    });
    var slot = {};
    bundleOrder.forEach(function (key) {
      var bd = bundles[key], r = srcs.indexOf(bd.s), n = slot[bd.s] = (slot[bd.s] || 0) + 1, last = "h" + bd.s;
      (heldOf[bd.s] || []).forEach(function (run) { last = "c" + bd.s + "_" + run[1]; });
      var ks = bd.gains.map(function (g) { return G.k[g]; }), lo = Math.min.apply(null, ks), hi = Math.max.apply(null, ks);
      var id = "g" + key;
      add(id, bd.gains.length + " \u00d7 " + bd.letter + "(" + (lo === hi ? lo : lo + ".." + hi) + ")", (maxLag + 1) * DX,
        r * DY + 30 * (n - 1), bd.pred ? "gain pred" : "gain");
      els[els.length - 1].data.title = bd.gains.map(function (g) {
        return bd.letter + "(" + G.k[g] + ") = " + fmt(G.value[g]) + " on " + sigName(G.source[g]) + "(t\u2212" + G.lag[g] + ")"; }).join("\n");
      wire(last, id, bd.pred ? "ifp" : "");
      var toState = bd.toState;
      add(bd.out, toState ? (OUTFB ? "\u03b2" : "x\u0302") + bd.row : "u" + bd.row, outX + DX,
        toState ? (D.nodes.states[v].indexOf(bd.row) * DY) : (srcs.length * DY + DY * 0.5 * D.nodes.actuators[v].indexOf(bd.row)),
        toState ? "summer pred" : "summer act");
      wire(id, bd.out, bd.pred ? "ifp" : "");
    });
    circuit = drawSvg(document.getElementById("mc-circuit"), els);
  }

  // the circuit as plain SVG: readable at 100 % (text 11 px), wheel to zoom about the pointer, drag
  // to pan, double-click to fit; the contract for tests is the <svg>'s viewBox and data-zoom
  var SVGNS = "http://www.w3.org/2000/svg";
  var panning = null;   // while the circuit is dragged: moves its view (one pair of listeners for every drawing)
  window.addEventListener("mousemove", function (ev) { if (panning) panning(ev); });
  window.addEventListener("mouseup", function () { panning = null; });
  function sv(tag, attrs, text) {
    var e = document.createElementNS(SVGNS, tag);
    for (var k in attrs) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    return e;
  }
  var SIZE = { cell: [24, 20], summer: [32, 32], link: [70, 22], sharing: [84, 22], gain: [84, 20] };
  function drawSvg(box, els) {
    box.textContent = "";
    var pos = {}, minX = Infinity, minY = Infinity, maxX = -Infinity, maxY = -Infinity;
    els.forEach(function (e) {
      if (e.group !== "nodes") return;
      var c = (e.classes || "").split(" ")[0], wh = SIZE[c] || [60, 20], p = e.position;
      var tw = c === "summer" || c === "cell" ? wh[0] : Math.max(wh[0], 6.6 * String(e.data.label).length + 10);
      pos[e.data.id] = { x: p.x, y: p.y, w: tw, h: wh[1] };
      minX = Math.min(minX, p.x - tw / 2); maxX = Math.max(maxX, p.x + tw / 2);
      minY = Math.min(minY, p.y - wh[1] / 2); maxY = Math.max(maxY, p.y + wh[1] / 2);
    });
    if (minX === Infinity) { minX = minY = 0; maxX = maxY = 10; }
    var svg = sv("svg", { id: "mc-circuit-svg", width: "100%", height: "100%", "font-family": "sans-serif" });
    var defs = sv("defs", {});
    [["a-k", BLACK], ["a-r", RED]].forEach(function (m) {
      var mk = sv("marker", { id: m[0], viewBox: "0 0 10 10", refX: 10, refY: 5, markerWidth: 6, markerHeight: 6, orient: "auto" });
      mk.appendChild(sv("path", { d: "M0,0 L10,5 L0,10 z", fill: m[1] })); defs.appendChild(mk);
    });
    svg.appendChild(defs);
    var g = sv("g", {});
    els.forEach(function (e) {
      if (e.group !== "edges") return;
      var a = pos[e.data.source], b = pos[e.data.target], red = (e.classes || "").indexOf("ifp") >= 0;
      if (!a || !b) return;
      var dx = b.x - a.x, dy = b.y - a.y, len = Math.sqrt(dx * dx + dy * dy) || 1;
      var shrink = Math.min(b.w, b.h) / 2 + 1;
      g.appendChild(sv("line", { x1: a.x, y1: a.y, x2: b.x - dx / len * shrink, y2: b.y - dy / len * shrink,
        stroke: red ? RED : BLACK, "stroke-width": 1, "marker-end": "url(#" + (red ? "a-r" : "a-k") + ")" }));
    });
    els.forEach(function (e) {
      if (e.group !== "nodes") return;
      var p = pos[e.data.id], cls = e.classes || "", grp = sv("g", { "class": "mc-block " + cls });
      var stroke = cls.indexOf("pred") >= 0 || cls.indexOf("link") >= 0 ? RED : cls.indexOf("summer") >= 0 ? "#2b6e2b" : "#555";
      grp.appendChild(cls.indexOf("summer") >= 0
        ? sv("circle", { cx: p.x, cy: p.y, r: p.w / 2, fill: "#fff", stroke: stroke })
        : sv("rect", { x: p.x - p.w / 2, y: p.y - p.h / 2, width: p.w, height: p.h, rx: cls.indexOf("gain") >= 0 ? 5 : 1,
          fill: "#fff", stroke: stroke }));
      grp.appendChild(sv("text", { x: p.x, y: p.y + 4, "text-anchor": "middle", "font-size": 11 }, e.data.label));
      grp.appendChild(sv("title", {}, e.data.title || e.data.label));
      g.appendChild(grp);
    });
    svg.appendChild(g);
    box.appendChild(svg);
    var pad = 12, full = { x: minX - pad, y: minY - pad, w: maxX - minX + 2 * pad, h: maxY - minY + 2 * pad };
    var vb = null;
    function pxWidth() { return box.clientWidth || 400; }
    function pxHeight() { return box.clientHeight || 300; }
    function set(x, y, w) {
      var h = w * pxHeight() / pxWidth();
      vb = { x: x, y: y, w: w, h: h };
      svg.setAttribute("viewBox", [x, y, w, h].map(function (n) { return n.toFixed(2); }).join(" "));
      svg.setAttribute("data-zoom", (pxWidth() / w).toFixed(4));
    }
    function fit() {
      var scale = Math.min(pxWidth() / full.w, pxHeight() / full.h);
      set(full.x, full.y, pxWidth() / scale);
    }
    // readable default: 100 % (one SVG unit a pixel) from the top left, or the whole circuit if it fits
    if (full.w <= pxWidth() && full.h <= pxHeight()) fit(); else set(full.x, full.y, pxWidth());
    function at(ev) {
      var r = svg.getBoundingClientRect();
      return { x: vb.x + (ev.clientX - r.left) / r.width * vb.w, y: vb.y + (ev.clientY - r.top) / r.height * vb.h };
    }
    svg.addEventListener("wheel", function (ev) {
      ev.preventDefault();
      var f = Math.exp((ev.deltaY || 0) * 0.0015), p = at(ev), w = Math.max(20, Math.min(vb.w * f, full.w * 20));
      var k = w / vb.w;
      set(p.x - (p.x - vb.x) * k, p.y - (p.y - vb.y) * k, w);
    }, { passive: false });
    svg.addEventListener("mousedown", function (ev) {
      var r = svg.getBoundingClientRect(), start = vb;
      panning = function (mv) {
        set(start.x - (mv.clientX - ev.clientX) / r.width * start.w, start.y - (mv.clientY - ev.clientY) / r.height * start.h, start.w);
      };
      ev.preventDefault();
    });
    svg.addEventListener("dblclick", fit);
    return { svg: svg, fit: fit };
  }

  // ------------------------------------------------------------------ jump box, summary attributes
  var box = document.getElementById("mc-jump-input");
  document.getElementById("mc-jump-form").addEventListener("submit", function (e) { e.preventDefault(); select(box.value); });
  var realized = (R.pathways || {}).realized || {};
  root.setAttribute("data-nodes", String(N));
  root.setAttribute("data-forward", String(realized.forward));
  root.setAttribute("data-predictive", String(OF ? realized.predictive : realized.predictive_ifp));
  root.setAttribute("data-communicative", String(OF ? realized.communicative : realized.communicative_ifp));
  if (OF) root.setAttribute("data-sensor-sharing", String(realized.sensor_sharing));
  // the first screen shows a node: #node=N in the address, else the most connected actuated node
  function hashNode() { var m = /(?:^#|&)node=(\d+)/.exec(location.hash || ""); return m ? Number(m[1]) : null; }
  window.addEventListener("hashchange", function () { var h = hashNode(); if (h !== null) select(h); });
  var first = hashNode();
  select(first !== null && first < N ? first : (D.first_node || 0));
  window.mesocircuitViewer = { net: net, select: select };   // for tests and the console
  net.ready(function () { root.setAttribute("data-ready", "1"); });
})();
