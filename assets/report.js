// freerotor's study report: draws the interactive diagrams of index.html with plotly.js from the
// data in <script id="report-data">. Every choice of what is shown (frequency range of interest,
// the focus of the decay axis, which branches are heavily damped) is made by freerotor and
// written in the data; this script only draws.
"use strict";
(function () {
  const R = JSON.parse(document.getElementById("report-data").textContent);
  const KIND_COLOURS = {
    "translational forward": "#1f77b4",
    "translational backward": "#6baed6",
    "rotational forward": "#d62728",
    "rotational backward": "#f28e8e",
    "axial": "#2ca02c",
    "torsional": "#9467bd",
  };
  const HEAVY = "#b8b8b8";
  const mode = (t) => (t.dir === "none" ? t.kind : t.kind + " " + t.dir);
  const zeta = (f, d) => d / Math.hypot(f, d);
  const logdec = (f, d) => (Math.abs(f) > 0 ? (2 * Math.PI * d) / Math.abs(f) : null);

  function hoverData(t, f, d) {
    return t.w.map((_, i) => [d[i], zeta(f[i], d[i]), logdec(f[i], d[i]), Math.abs(f[i])]);
  }
  const HOVER =
    "<b>%{meta}</b><br>speed %{x:.5g} rad/s<br>whirl speed %{customdata[3]:.5g} rad/s" +
    "<br>decay rate %{customdata[0]:.4g} 1/s<br>damping ratio %{customdata[1]:.3g}" +
    "<br>log decrement %{customdata[2]:.3g}<extra></extra>";

  // the traces of one set of branches; `y` picks what is drawn against speed
  function branchTraces(traces, y, colourBy, opts) {
    const out = [];
    const seen = new Set();
    for (const t of traces) {
      if (opts.filter && !opts.filter(t)) continue;
      const m = mode(t);
      const group = t.heavy ? "heavily damped (\u03b6 > 0.3)" : m;
      const first = !seen.has(group);
      seen.add(group);
      const f = t.f;
      const d = t.d;
      const cd = hoverData(t, f, d);
      const colour = t.heavy ? HEAVY : KIND_COLOURS[m] || "#444";
      const tr = {
        type: "scatter",
        x: t.w,
        y: y(f, d),
        customdata: cd,
        meta: "branch " + t.id + ": " + m + (opts.sampled ? " (sampled loop)" : ""),
        hovertemplate: HOVER,
        name: group,
        legendgroup: group,
        showlegend: first,
        line: { color: colour, width: t.heavy ? 1 : 1.8, dash: t.dir === "backward" ? "dash" : opts.dash || "solid" },
        opacity: t.heavy ? 0.6 : 1,
      };
      if (colourBy === "logdec" && !t.heavy) {
        tr.mode = "lines+markers";
        tr.marker = {
          size: 5,
          color: cd.map((c) => (c[2] === null ? NaN : c[2])),
          colorscale: "RdYlBu",
          cmin: 0,
          cmax: R.logdec_colour_max,
          showscale: first && out.every((o) => !o.marker || !o.marker.showscale),
          colorbar: { title: { text: "log dec" }, len: 0.8 },
        };
        tr.line.color = "rgba(120,120,120,0.5)";
      } else {
        tr.mode = "lines";
      }
      out.push(tr);
    }
    return out;
  }

  function speedShapes(yref) {
    const [lo, hi] = R.operating_range;
    const s = [];
    if (hi > lo) {
      s.push({ type: "rect", xref: "x", yref: yref, x0: lo, x1: hi, y0: 0, y1: 1, fillcolor: "rgba(44,160,44,0.12)", line: { width: 0 }, layer: "below" });
    }
    s.push({ type: "line", xref: "x", yref: yref, x0: R.operating, x1: R.operating, y0: 0, y1: 1, line: { color: "#2ca02c", width: 2 } });
    return s;
  }

  function baseLayout(title, ytitle, extra) {
    return Object.assign(
      {
        title: { text: title, font: { size: 14 } },
        margin: { l: 80, r: 20, t: 40, b: 40 },
        xaxis: { title: { text: "spin speed [rad/s]" }, range: R.speed_range, zeroline: false },
        yaxis: { title: { text: ytitle, standoff: 8 }, automargin: true },
        hovermode: "closest",
        legend: { font: { size: 11 }, groupclick: "togglegroup", orientation: "h", y: -0.24 },
        height: 470,
      },
      extra || {}
    );
  }

  const CONFIG = { displaylogo: false, responsive: true };

  function campbell(div, plant, colourBy) {
    const c = plant.campbell;
    const traces = branchTraces(c.traces, (f) => f.map(Math.abs), colourBy, { filter: (t) => t.inband });
    const top = R.speed_range[1];
    for (const k of R.orders) {
      traces.push({
        type: "scatter", mode: "lines", x: [0, top], y: [0, Math.abs(k) * top],
        name: k + "\u00d7 excitation", line: { color: "#555", dash: "dot", width: 1.2 },
        hovertemplate: k + "\u00d7 spin<extra></extra>",
      });
    }
    if (c.critical.length) {
      traces.push({
        type: "scatter", mode: "markers", name: "critical speeds",
        x: c.critical.map((k) => k.w), y: c.critical.map((k) => Math.abs(k.f)),
        marker: { symbol: "circle-open", size: 12, color: "#000", line: { width: 2 } },
        text: c.critical.map((k) => k.text),
        hovertemplate: "%{text}<extra></extra>",
      });
    }
    const layout = baseLayout("Campbell diagram: " + plant.title, "whirl speed [rad/s]", {
      shapes: speedShapes("paper"),
    });
    layout.yaxis.range = [0, R.frequency_max];
    return Plotly.newPlot(div, traces, layout, CONFIG);
  }

  function thresholdShapes(th) {
    const s = [];
    const notes = [];
    for (const t of th) {
      if (t.bracket) {
        s.push({ type: "rect", xref: "x", yref: "paper", x0: t.bracket[0], x1: t.bracket[1], y0: 0, y1: 1, fillcolor: "rgba(176,0,0,0.18)", line: { width: 0 } });
      } else {
        s.push({ type: "line", xref: "x", yref: "paper", x0: t.w, x1: t.w, y0: 0, y1: 1, line: { color: "#b00", width: 1.5 } });
      }
      // the speed as a short label, staggered so close thresholds stay apart; the whole text on
      // hovering it
      notes.push({ x: t.w, y: 1 - 0.06 * (notes.length % 4), xref: "x", yref: "paper", yanchor: "top", xanchor: "left", showarrow: false, text: t.label, hovertext: t.text, font: { size: 10, color: "#b00" }, bgcolor: "rgba(255,255,255,0.7)" });
    }
    return [s, notes];
  }

  function decay(div, title, set, colourBy, opts) {
    const light = (t) => !t.heavy;
    const sampled = opts && opts.sampled && set.sampled_traces && set.sampled_traces.length;
    let traces = branchTraces(sampled ? set.sampled_traces : set.traces, (f, d) => d, colourBy, { filter: light, sampled: sampled });
    if (opts && opts.withContinuous) {
      traces = traces.concat(
        branchTraces(set.traces, (f, d) => d, "kind", { filter: light, dash: "dot" }).map((t) => Object.assign(t, { name: t.name + " (continuous)", legendgroup: t.legendgroup + " continuous", opacity: 0.7 }))
      );
    }
    const [ts, notes] = thresholdShapes(set.thresholds);
    const unstable = { type: "rect", xref: "paper", yref: "y", x0: 0, x1: 1, y0: set.decay_range[0] - 1e9 * Math.abs(set.decay_range[0] || 1), y1: 0, fillcolor: "rgba(244,199,195,0.55)", line: { width: 0 }, layer: "below" };
    const layout = baseLayout(title, "decay rate [1/s] (below 0: unstable)", {
      shapes: [unstable].concat(speedShapes("paper"), ts),
      annotations: notes,
    });
    layout.yaxis.range = set.decay_range;
    return Plotly.newPlot(div, traces, layout, CONFIG);
  }

  function heavy(div, title, set) {
    const traces = branchTraces(set.traces, (f, d) => d, "kind", { filter: (t) => t.heavy });
    if (!traces.length) {
      div.remove();
      return Promise.resolve();
    }
    const layout = baseLayout(title, "decay rate [1/s], log scale", { height: 300, showlegend: false });
    layout.yaxis.type = "log";
    return Plotly.newPlot(div, traces, layout, CONFIG);
  }

  function shapes(div, plant) {
    const sh = plant.shapes;
    const x = sh.bodies.map((_, i) => i);
    const traces = sh.modes.map((m) => ({
      type: "scatter", mode: "lines+markers", x: x, y: m.z, name: m.name, meta: m.name,
      text: sh.bodies,
      hovertemplate: "%{meta}<br>%{text}<br>lateral %{y:.3f}<extra></extra>",
    }));
    const layout = baseLayout("Mode shapes at the operating speed " + R.operating + " rad/s", "lateral displacement (largest = 1)", { height: 360 });
    layout.xaxis = { title: { text: "body along the chain" } };
    return Plotly.newPlot(div, traces, layout, CONFIG);
  }

  function stabilityMap(div) {
    const m = R.map;
    const layout = baseLayout("Stability map: least decay rate at " + R.operating + " rad/s [1/s]", m.y_title, {
      xaxis: { title: { text: m.x_title }, type: "category" },
      height: 460,
    });
    layout.yaxis.type = "category";
    return Plotly.newPlot(div, [{
      type: "heatmap", x: m.x, y: m.y, z: m.z, text: m.text, texttemplate: "%{text}",
      customdata: m.labels, hovertemplate: "%{customdata}<br>least decay rate %{text} 1/s<extra></extra>",
      colorscale: "RdBu", reversescale: true, zmid: 0, zmin: -m.zabs, zmax: m.zabs,
      colorbar: { title: { text: "asinh(d/" + m.dref + ")" }, tickvals: m.tickvals, ticktext: m.ticktext },
    }], layout, CONFIG);
  }

  // an uncertainty study's histograms: bars over the bins, the required value in red
  function histogram(h) {
    const x = h.counts.map((_, j) => 0.5 * (h.edges[j] + h.edges[j + 1]));
    const w = h.counts.map((_, j) => h.edges[j + 1] - h.edges[j]);
    const range = h.counts.map((_, j) => [h.edges[j], h.edges[j + 1]]);
    const layout = baseLayout(h.title, "samples", { xaxis: { title: { text: h.x_title } }, height: 400, bargap: 0.02 });
    if (h.required !== null) {
      layout.shapes = [{ type: "line", xref: "x", yref: "paper", x0: h.required, x1: h.required, y0: 0, y1: 1, line: { color: "#b00", width: 2 } }];
    }
    return Plotly.newPlot(document.getElementById(h.id), [{
      type: "bar", x: x, y: h.counts, width: w, customdata: range, marker: { color: "#1f77b4" },
      hovertemplate: "%{y} samples in [%{customdata[0]:.5g}, %{customdata[1]:.5g})<extra></extra>",
    }], layout, CONFIG);
  }

  const jobs = [];
  function drawAll(colourBy) {
    jobs.length = 0;
    if (R.map) jobs.push(stabilityMap(document.getElementById("stability-map")));
    (R.histograms || []).forEach((h) => jobs.push(histogram(h)));
    R.plants.forEach((p, g) => {
      jobs.push(campbell(document.getElementById("campbell-" + g), p, colourBy));
      jobs.push(decay(document.getElementById("decay-" + g), "Decay rates: " + p.title, p.campbell, colourBy));
      jobs.push(heavy(document.getElementById("heavy-" + g), "Heavily damped and out-of-range modes: " + p.title, p.campbell));
      if (p.shapes) jobs.push(shapes(document.getElementById("shapes-" + g), p));
      p.closed.forEach((c, j) => {
        jobs.push(decay(document.getElementById("closed-" + g + "-" + j), "Closed loop: " + c.title + " (sampled solid, continuous dotted)", c, colourBy, { sampled: true, withContinuous: true }));
      });
    });
    return Promise.all(jobs);
  }
  const sel = document.getElementById("colour-by");
  if (sel) {
    sel.addEventListener("change", () => {
      document.body.dataset.plotsDone = "false";
      drawAll(sel.value).then(() => (document.body.dataset.plotsDone = "true"));
    });
  }
  drawAll("kind").then(() => (document.body.dataset.plotsDone = "true"));
})();
