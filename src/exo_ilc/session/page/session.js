// The therapist's page: plain SVG charts drawn from the session's data (no library, no network).
// EXO_DATA is the data inlined by a report; null on a live page, which polls /api/version.
(function () {
  "use strict";
  var NS = "http://www.w3.org/2000/svg";
  var COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
  // "q1 shoulder abduction": the column's name and the arm's own name for the joint
  function jointName(data, j) {
    var own = (data.joint_names || [])[j];
    return data.joints[j] + (own ? " " + String(own).replace(/_/g, " ") : "");
  }

  function el(tag, attrs, parent) {
    var e = document.createElementNS(NS, tag);
    for (var k in attrs) { e.setAttribute(k, attrs[k]); }
    if (parent) { parent.appendChild(e); }
    return e;
  }
  function text(parent, x, y, s, anchor, size) {
    var t = el("text", {x: x, y: y, "font-size": size || 11, "text-anchor": anchor || "start"},
               parent);
    t.textContent = s;
    return t;
  }
  function fmt(v) {
    if (v === null || v === undefined || !isFinite(v)) { return "-"; }
    var a = Math.abs(v);
    return (a !== 0 && (a < 1e-2 || a >= 1e4)) ? v.toExponential(2) : String(+v.toPrecision(3));
  }
  function ticks(lo, hi, n) {
    var step = Math.pow(10, Math.floor(Math.log10((hi - lo) / n || 1)));
    var m = (hi - lo) / step;
    step *= m > 5 * n ? 5 : m > 2 * n ? 2 : 1;
    var out = [];
    for (var i = Math.ceil(lo / step); i * step <= hi + 1e-9 * step; i++) {
      out.push(+(i * step).toPrecision(12));
    }
    return out;
  }

  // chart(parent, {title, xlabel, ylabel, logy, series: [{x, y, color, width, dash, name,
  //   marker}], hlines: [{y, color, dash, name}]})
  function chart(parent, spec) {
    // The legend sits in rows above the plot box and the labels of the horizontal lines in
    // the right margin, so that neither covers a curve or a point.
    var W = 460, L = 58, R = 70, B = 38;
    // legend entries flow left to right (width estimated from the text), wrapping in rows
    var slots = [], lx = L, row = 0;
    spec.series.forEach(function (s) {
      if (!s.name) { return; }
      var w = 17 + 6.5 * String(s.name).length + 12;
      if (lx > L && lx + w > W - 4) { lx = L; row++; }
      slots.push([lx, 30 + row * 13]);
      lx += w;
    });
    var T = 24 + (slots.length ? row + 1 : 0) * 13, H = 222 + T + B;
    var box = document.createElement("div");
    box.className = "chart";
    parent.appendChild(box);
    var svg = el("svg", {viewBox: "0 0 " + W + " " + H, role: "img"}, box);
    var xs = [], ys = [];
    function f(v) { return spec.logy ? (v > 0 ? Math.log10(v) : null) : v; }
    spec.series.forEach(function (s) {
      s.x.forEach(function (v) { xs.push(v); });
      s.y.forEach(function (v) { var w = f(v); if (w !== null && isFinite(w)) { ys.push(w); } });
    });
    (spec.hlines || []).forEach(function (h) { var w = f(h.y); if (w !== null) { ys.push(w); } });
    if (!xs.length || !ys.length) { text(svg, W / 2, H / 2, "no data yet", "middle"); return; }
    var x0 = Math.min.apply(null, xs), x1 = Math.max.apply(null, xs);
    var y0 = Math.min.apply(null, ys), y1 = Math.max.apply(null, ys);
    if (x1 === x0) { x0 -= 0.5; x1 += 0.5; }
    if (y1 === y0) { y0 -= 0.5; y1 += 0.5; }
    var pad = 0.05 * (y1 - y0); y0 -= pad; y1 += pad;
    function px(v) { return L + (v - x0) / (x1 - x0) * (W - L - R); }
    function py(v) { return T + (y1 - v) / (y1 - y0) * (H - T - B); }
    el("rect", {x: L, y: T, width: W - L - R, height: H - T - B, fill: "none", stroke: "#999",
                "class": "plot"}, svg);
    ticks(x0, x1, 6).filter(function (v) {
      return !spec.integerX || v === Math.round(v); }).forEach(function (v) {
      el("line", {x1: px(v), x2: px(v), y1: T, y2: H - B, stroke: "#eee"}, svg);
      text(svg, px(v), H - B + 13, fmt(v), "middle");
    });
    var yt = spec.logy ? ticks(Math.floor(y0), Math.ceil(y1), 6).filter(function (v) {
      return v === Math.round(v) && v >= y0 && v <= y1; }) : ticks(y0, y1, 5);
    yt.forEach(function (v) {
      el("line", {x1: L, x2: W - R, y1: py(v), y2: py(v), stroke: "#eee"}, svg);
      text(svg, L - 4, py(v) + 4, spec.logy ? "1e" + v : fmt(v), "end");
    });
    var title = text(svg, 4, 14, spec.title, "start", 12);
    title.setAttribute("font-weight", "bold");
    title.setAttribute("class", "title");
    text(svg, (L + W - R) / 2, H - 6, spec.xlabel || "", "middle");
    var yl = text(svg, 12, (T + H - B) / 2, spec.ylabel || "", "middle");
    yl.setAttribute("transform", "rotate(-90 12 " + (T + H - B) / 2 + ")");
    var shown = (spec.hlines || []).filter(function (h) {
      var w = f(h.y);
      return w !== null && w >= y0 && w <= y1;
    }).sort(function (a, b) { return f(b.y) - f(a.y); });
    var lastY = -Infinity;
    shown.forEach(function (h) {
      var w = f(h.y), y = Math.max(py(w) + 4, lastY + 12);
      lastY = y;
      el("line", {x1: L, x2: W - R, y1: py(w), y2: py(w), stroke: h.color || "#000",
                  "stroke-dasharray": h.dash || "5,3"}, svg);
      var label = text(svg, W - R + 4, y, h.name || "", "start", 10);
      label.setAttribute("fill", h.color || "#000");
      label.setAttribute("class", "hlabel");
    });
    var legend = 0;
    spec.series.forEach(function (s) {
      var d = "", pen = false;
      for (var i = 0; i < s.x.length; i++) {
        var w = f(s.y[i]);
        if (w === null || !isFinite(w)) { pen = false; continue; }
        d += (pen ? "L" : "M") + px(s.x[i]).toFixed(1) + " " + py(w).toFixed(1);
        pen = true;
        if (s.marker) {
          el("circle", {cx: px(s.x[i]), cy: py(w), r: 3, stroke: s.color,
                        fill: s.markerFill ? s.markerFill[i] : s.color}, svg);
        }
      }
      if (!s.marker || s.line) {
        el("path", {d: d, fill: "none", stroke: s.color, "stroke-width": s.width || 1.2,
                    "stroke-dasharray": s.dash || ""}, svg);
      }
      if (s.name) {
        var lx = slots[legend][0], ly = slots[legend][1];
        el("line", {x1: lx, x2: lx + 14, y1: ly - 3, y2: ly - 3, stroke: s.color,
                    "stroke-width": 2, "stroke-dasharray": s.dash || ""}, svg);
        text(svg, lx + 17, ly, s.name, "start", 10).setAttribute("class", "legend");
        legend++;
      }
    });
  }

  function clear(id) { var e = document.getElementById(id); e.innerHTML = ""; return e; }

  var DEG = 180 / Math.PI;
  function deg(v) { return v === null || v === undefined ? null : v * DEG; }
  function pct(v, limit) {
    return v === null || v === undefined || !limit ? null : 100 * Math.abs(v) / limit;
  }

  function header(data) {
    var row = document.querySelector("#trials thead tr");
    row.innerHTML = "";
    var names = ["trial", "file"];
    data.joints.forEach(function (q) { names.push("max |e| " + q + " (deg)"); });
    names.push("peak torque (% of limit)", "robot share (%)", "result", "");
    names.forEach(function (n, i) {
      var th = document.createElement("th");
      th.textContent = n;
      if (i === 1 || i >= names.length - 2) { th.className = "l"; }
      row.appendChild(th);
    });
  }

  // the movement measures of each trial: range of motion per joint, peak speed, smoothness
  function movementTable(data) {
    var row = document.querySelector("#movement thead tr");
    row.innerHTML = "";
    var names = ["trial"];
    data.joints.forEach(function (q) { names.push("range " + q + " (deg)"); });
    names.push("peak speed (deg/s)", "SPARC", "LDLJ");
    names.forEach(function (n) {
      var th = document.createElement("th");
      th.textContent = n;
      row.appendChild(th);
    });
    var body = document.querySelector("#movement tbody");
    body.innerHTML = "";
    data.trials.forEach(function (tr) {
      var m = tr.movement || {}, line = document.createElement("tr");
      var rom = m.range_of_motion || data.joints.map(function () { return null; });
      var cells = [tr.trial].concat(rom.map(function (v) { return fmt(deg(v)); }))
        .concat([fmt(deg(m.peak_speed)), fmt(m.sparc), fmt(m.ldlj)]);
      cells.forEach(function (c) {
        var td = document.createElement("td");
        td.textContent = c;
        line.appendChild(td);
      });
      body.appendChild(line);
    });
  }

  function draw(data) {
    var trials = data.trials, nj = data.joints.length, last = trials[trials.length - 1];
    document.getElementById("title").textContent = "Session " + data.name + " - law " + data.law;
    var best = data.best_trial ? "best trial " + data.best_trial + "; " : "";
    document.getElementById("summary").textContent = trials.length + " trial(s); " + best +
      "tolerance " + fmt(deg(data.tolerance)) + " deg, assist band " + fmt(deg(data.band)) +
      " deg (largest error over the trial, any joint)";
    document.getElementById("updated").textContent = "updated " + new Date().toLocaleTimeString();
    // the table
    header(data);
    var body = document.querySelector("#trials tbody");
    body.innerHTML = "";
    trials.forEach(function (tr) {
      var row = document.createElement("tr");
      row.className = tr.verdict;
      var result = tr.verdict + (tr.reason ? ": " + tr.reason : "");
      var peak = (tr.peak_torque || []).map(function (v, j) {
        return pct(v, data.effort_limit[j]); });
      var worst = peak.length ? Math.max.apply(null, peak.map(function (v) {
        return v === null ? -Infinity : v; })) : null;
      var cells = [tr.trial, tr.file].concat(tr.max_abs_error.map(function (v) {
        return fmt(deg(v)); }))
        .concat([worst === null || !isFinite(worst) ? "-" : fmt(worst),
                 tr.robot_share === null ? "-" : fmt(100 * tr.robot_share), result]);
      cells.forEach(function (c, i) {
        var td = document.createElement("td");
        td.textContent = c;
        if (i === 1 || i === cells.length - 1) { td.className = "l"; }
        row.appendChild(td);
      });
      var td = document.createElement("td");
      td.className = "l keep";
      if (tr.verdict !== "excluded" && !data.static) {
        var b = document.createElement("button");
        b.textContent = "exclude";
        b.setAttribute("data-trial", tr.trial);
        b.onclick = function () { exclude(tr.trial); };
        td.appendChild(b);
      }
      row.appendChild(td);
      body.appendChild(row);
    });
    movementTable(data);
    // angles, one chart per joint
    var t = data.t, k, j;
    var angles = clear("angles");
    for (j = 0; j < nj; j++) {
      var series = [{x: t, y: data.q_ref_deg[j], color: "#000", width: 2, dash: "6,3",
                     name: "reference"}];
      for (k = 0; k < trials.length; k++) {
        series.push({x: t, y: trials[k].q_deg[j], color: COLORS[k % COLORS.length],
                     name: "trial " + trials[k].trial, dash: trials[k].verdict === "accepted" ?
                     "" : "2,2"});
      }
      chart(angles, {title: jointName(data, j), xlabel: "t (s)",
                     ylabel: "angle (deg)", series: series});
    }
    // errors per trial
    var errors = clear("errors"), ks = trials.map(function (x) { return x.trial; });
    var eseries = [];
    for (j = 0; j < nj; j++) {
      eseries.push({x: ks, y: trials.map(function (x) { return deg(x.max_abs_error[j]); }),
                    color: COLORS[j % COLORS.length], name: jointName(data, j), marker: true,
                    line: true, markerFill: trials.map(function (x) {
                      return x.verdict === "accepted" ? COLORS[j % COLORS.length] : "#fff"; })});
    }
    chart(errors, {title: "max |e| per trial (open circles: rejected or excluded)",
                   xlabel: "trial", integerX: true, ylabel: "max |e| (deg)", logy: true,
                   series: eseries,
                   hlines: [{y: deg(data.tolerance), name: "tolerance"},
                            {y: deg(data.band), color: "#2ca02c", name: "assist band"}]});
    var shares = trials.filter(function (x) { return x.robot_share !== null; });
    if (shares.length) {
      chart(errors, {title: "who did the work: robot and patient (% of it)", xlabel: "trial",
                     integerX: true,
                     ylabel: "% of the work", series: [
                       {x: shares.map(function (x) { return x.trial; }), y: shares.map(
                         function (x) { return 100 * x.robot_share; }), color: "#d62728",
                        name: "robot", marker: true, line: true},
                       {x: shares.map(function (x) { return x.trial; }), y: shares.map(
                         function (x) { return 100 * (1 - x.robot_share); }), color: "#1f77b4",
                        name: "patient", marker: true, line: true}]});
    }
    // torques against limits
    var torques = clear("torques");
    for (j = 0; j < nj; j++) {
      var ts = [];
      for (k = 0; k < trials.length; k++) {
        ts.push({x: t, y: trials[k].tau[j], color: COLORS[k % COLORS.length],
                 name: "trial " + trials[k].trial});
      }
      var lim = data.effort_limit[j];
      chart(torques, {title: "torque " + (jointName(data, j)), xlabel: "t (s)",
                      ylabel: "N m", series: ts, hlines: [
                        {y: lim, color: "#d62728", name: "limit " + fmt(lim)},
                        {y: -lim, color: "#d62728", name: "-" + fmt(lim)}]});
    }
    // next feedforward
    document.getElementById("next").textContent = "next trial runs " + data.next.file + ": " +
      data.next.source;
    var ff = clear("feedforward"), taus = [], shares = [];
    for (j = 0; j < nj; j++) {
      var lj = data.effort_limit[j];
      taus.push({x: t, y: data.next.tau_ff[j], color: COLORS[j % COLORS.length],
                 name: data.joints[j]});
      shares.push({x: t, y: data.next.tau_ff[j].map(function (v) {
        return v === null ? null : 100 * v / lj; }), color: COLORS[j % COLORS.length],
        name: data.joints[j]});
    }
    chart(ff, {title: "feedforward torque along the reference (% of each joint's limit)",
               xlabel: "t (s)", ylabel: "% of limit", series: shares,
               hlines: [{y: 100, color: "#d62728", name: "limit"},
                        {y: -100, color: "#d62728", name: "-limit"}]});
    chart(ff, {title: "feedforward torque along the reference (N m)", xlabel: "t (s)",
               ylabel: "N m", series: taus});
    window.EXO_VERSION = data.version;
  }

  function exclude(trial) {
    var reason = window.prompt("Exclude trial " + trial + " from the learning. Reason:");
    if (!reason) { return; }
    fetch("api/exclude", {method: "POST", headers: {"Content-Type": "application/json"},
                          body: JSON.stringify({trial: trial, reason: reason})})
      .then(function (r) { return r.json(); })
      .then(function (x) { if (x.error) { window.alert(x.error); } poll(true); });
  }

  var version = null, frameVersion = null;
  function poll(force) {
    fetch("api/version").then(function (r) { return r.json(); }).then(function (v) {
      if (!force && v.version === version) { return; }
      version = v.version;
      return fetch("api/state").then(function (r) { return r.json(); }).then(function (d) {
        draw(d);
        var trialsPart = version.split("-")[0];
        if (frameVersion !== trialsPart && d.trials.length) {
          frameVersion = trialsPart;
          document.getElementById("playback").src = "playback?v=" + encodeURIComponent(version);
        }
      });
    }).catch(function () {
      document.getElementById("updated").textContent = "server not reachable; retrying";
    });
  }

  if (window.EXO_DATA) {
    window.EXO_DATA.static = true;
    draw(window.EXO_DATA);
  } else {
    poll(true);
    setInterval(poll, 500);
  }
})();
