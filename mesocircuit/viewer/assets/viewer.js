/* mesocircuit viewer: draws the network (cytoscape.js, preset layout computed by the compiler) and,
   for the selected node, its circuit, memory patch (lag x source heat map), equations and counts,
   all from the JSON embedded in #mc-data. Contract for tests: #mesocircuit gets data-ready="1" and
   the realized counts; #mc-panel gets data-node and data-memory-cells of the selected node. */
(function () {
  "use strict";
  var root = document.getElementById("mesocircuit");
  var D = JSON.parse(document.getElementById("mc-data").textContent);
  var R = D.report;
  var RED = "#d62728", BLACK = "#111111", GREY = "#9a9a9a";
  var SYM = { dhat: "\u03b4\u0302", w: "w", x: "x" }[D.signal] || "s";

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
  for (i = 0; i < L.source.length; i++) {
    var w = maxLinkGain > 0 ? 1 + 5 * L.max_gain[i] / maxLinkGain : 1;
    elements.push({ group: "edges", data: { id: "l" + i, idx: i, source: "n" + L.source[i],
      target: "n" + L.target[i], ifp: L.ifp[i] ? 1 : 0, w: w } });
  }
  var nodeSize = Math.max(6, Math.min(28, 2600 / Math.max(N, 1)));
  var net = cytoscape({
    container: document.getElementById("mc-net"), elements: elements, layout: { name: "preset" },
    minZoom: 0.05, maxZoom: 8, boxSelectionEnabled: false, autounselectify: false,
    textureOnViewport: N > 500, hideEdgesOnViewport: N > 500,
    style: [
      { selector: "node", style: { width: nodeSize, height: nodeSize, "background-color": "#ffffff",
        "border-width": 1.5, "border-color": "#2b6e2b", label: N <= 64 ? "data(label)" : "",
        "font-size": Math.max(6, nodeSize * 0.55), "text-valign": "center", "text-halign": "center" } },
      { selector: "node[act = 1]", style: { "background-color": "#2b8a3e", color: "#ffffff" } },
      { selector: "node:selected", style: { "border-width": 4, "border-color": "#1f5fbf" } },
      { selector: "edge", style: { width: "data(w)", "line-color": BLACK, "target-arrow-color": BLACK,
        "target-arrow-shape": N <= 200 ? "triangle" : "none", "curve-style": N <= 200 ? "bezier" : "haystack",
        "arrow-scale": 0.7, opacity: 0.8 } },
      { selector: "edge[ifp = 1]", style: { "line-color": RED, "target-arrow-color": RED, "line-style": "dashed" } },
      { selector: "edge.hl", style: { opacity: 1, "z-index": 9, "line-color": "#1f5fbf", "target-arrow-color": "#1f5fbf" } }
    ]
  });
  net.fit(undefined, 36);

  var tip = document.getElementById("mc-tip");
  function linkText(j) {
    return "link " + L.source[j] + " \u2192 " + L.target[j] + (L.ifp[j] ? " (communicative IFP)" : " (sensed data)") +
      "\nlatency " + L.latency[j] + " step" + (L.latency[j] === 1 ? "" : "s") + "; states " + L.states[j].join(", ") +
      "\ncarries " + SYM + " to " + L.gains[j] + " gain" + (L.gains[j] === 1 ? "" : "s") + ", largest |g| = " + fmt(L.max_gain[j]);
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
      ["links out", linksOut[v].map(function (j) { return L.target[j]; }).join(", ") || "none"],
      ["memory cells", String(D.nodes.cells[v])], ["gains", String(gainsAt[v].length)]];
    rows.forEach(function (r) { var tr = el("tr"); tr.appendChild(el("td", null, r[0])); tr.appendChild(el("td", null, r[1])); t.appendChild(tr); });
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
    c.font = "10px sans-serif"; c.fillStyle = "#333";
    for (var l = 0; l <= maxLag; l++) if (l % 2 === 0 || maxLag < 12) c.fillText(String(l), left + l * cw + 3, 12);
    srcs.forEach(function (s, r) {
      c.fillStyle = "#333"; c.fillText("x" + s + " @n" + D.state_node[s], 2, top + r * ch + 12);
      for (var l = 0; l <= maxLag; l++) {
        var k = s + ":" + l, h = held[k], rd = read[k];
        c.fillStyle = h && rd ? "#d62728" : h ? "#f4a6a6" : rd ? "#6b6b6b" : "#f2f2f2";
        c.fillRect(left + l * cw + 1, top + r * ch + 1, cw - 2, ch - 2);
      }
    });
    document.getElementById("mc-heat-note").textContent = srcs.length + " source state(s) \u00d7 lags 0.." + maxLag +
      ": dark red = cell held and read by a gain, pink = held only (passes the value on), grey = read at the arrival lag (no cell)";
  }

  function term(g) {
    var lag = G.lag[g], t = lag === 0 ? "t" : "t\u2212" + lag;
    var v = G.value[g], sign = v < 0 ? " \u2212 " : " + ";
    return { sign: sign, text: fmt(Math.abs(v)) + "\u00b7" + SYM + G.source[g] + "(" + t + ")" };
  }
  function sum(lhs, list) {
    if (!list.length) return lhs + " = 0";
    var s = lhs + " =";
    list.forEach(function (g, n) { var tm = term(g); s += (n === 0 ? (tm.sign === " \u2212 " ? " \u2212" : "") + " " : tm.sign) + tm.text; });
    return s;
  }
  function drawEquations(v) {
    var lines = [], byRow = {};
    gainsAt[v].forEach(function (g) { var key = G.letter[g] + G.row[g]; (byRow[key] = byRow[key] || []).push(g); });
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
      var y = r * DY, own = D.state_node[s] === v, lat = latencyOf[s] || 0, ifpIn = false;
      linksIn[v].forEach(function (j) { if (L.states[j].indexOf(s) >= 0 && L.ifp[j]) ifpIn = true; });
      var head = "h" + s;
      add(head, own ? (D.signal === "dhat" ? "\u03b4\u0302" : D.signal) + s : "from n" + D.state_node[s] + " (\u03bb=" + lat + ")",
        lat * DX - DX, y, own ? "summer" : "link");
      var prev = head, prevLag = lat;
      (heldOf[s] || []).forEach(function (run) {
        for (var l = run[0]; l <= run[1]; l++) { var id = "c" + s + "_" + l; add(id, "z\u207b\u00b9", l * DX, y, "cell"); wire(prev, id, ifpIn || own ? "ifp" : ""); prev = id; prevLag = l; }
      });
    });
    var stack = {};
    gainsAt[v].forEach(function (g) {
      var s = G.source[g], r = srcs.indexOf(s), l = G.lag[g], tap = seen["c" + s + "_" + l] ? "c" + s + "_" + l : "h" + s;
      var key = s + ":" + l; stack[key] = (stack[key] || 0) + 1;
      var id = "g" + g, pred = G.letter[g] === "R";
      add(id, G.letter[g] + "(" + G.k[g] + ")", l * DX + 12 * (stack[key] - 1), r * DY + 26 + 14 * (stack[key] - 1), pred ? "gain pred" : "gain");
      wire(tap, id, pred ? "ifp" : "");
      var out = pred ? "xh" + G.row[g] : "u" + G.row[g];
      add(out, pred ? "x\u0302" + G.row[g] : "u" + G.row[g], outX, pred ? (D.nodes.states[v].indexOf(G.row[g]) * DY) : (srcs.length * DY + DY * 0.5 * D.nodes.actuators[v].indexOf(G.row[g])), pred ? "summer pred" : "summer act");
      wire(id, out, pred ? "ifp" : "");
    });
    if (circuit) circuit.destroy();
    circuit = cytoscape({ container: document.getElementById("mc-circuit"), elements: els, layout: { name: "preset" },
      minZoom: 0.05, maxZoom: 6, style: [
        { selector: "node", style: { label: "data(label)", "font-size": 9, "text-valign": "center", "text-halign": "center",
          width: 34, height: 18, shape: "round-rectangle", "background-color": "#fff", "border-width": 1, "border-color": "#555" } },
        { selector: ".cell", style: { shape: "rectangle", width: 22, height: 18 } },
        { selector: ".summer", style: { shape: "ellipse", width: 30, height: 30, "border-color": "#2b6e2b" } },
        { selector: ".link", style: { shape: "tag", width: 64, "border-color": RED } },
        { selector: ".gain", style: { width: 38, height: 14, "font-size": 8 } },
        { selector: ".pred", style: { "border-color": RED } },
        { selector: "edge", style: { width: 1, "line-color": BLACK, "target-arrow-shape": "triangle", "target-arrow-color": BLACK,
          "arrow-scale": 0.5, "curve-style": "straight" } },
        { selector: "edge.ifp", style: { "line-color": RED, "target-arrow-color": RED } }
      ] });
    circuit.fit(undefined, 10);
  }

  // ------------------------------------------------------------------ jump box, summary attributes
  var box = document.getElementById("mc-jump-input");
  document.getElementById("mc-jump-form").addEventListener("submit", function (e) { e.preventDefault(); select(box.value); });
  var realized = (R.pathways || {}).realized || {};
  root.setAttribute("data-nodes", String(N));
  root.setAttribute("data-forward", String(realized.forward));
  root.setAttribute("data-predictive", String(realized.predictive_ifp));
  root.setAttribute("data-communicative", String(realized.communicative_ifp));
  net.ready(function () { root.setAttribute("data-ready", "1"); });
})();
