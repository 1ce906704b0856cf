// freerotor's design page: draws the plots of index.html with plotly.js from the data in
// <script id="design-data">. Every choice of what is shown (which alternatives are far off the
// design's axis, the zones, the bands) is made by freerotor and written in the data, traces and
// layouts ready for plotly; this script only draws.
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("design-data").textContent);
  const CONFIG = { displaylogo: false, responsive: true };
  const drawn = D.plots.map((p) => {
    const div = document.getElementById(p.id);
    if (!div) return Promise.resolve();
    return Plotly.newPlot(div, p.traces, p.layout, CONFIG);
  });
  Promise.all(drawn).then(() => (document.body.dataset.plotsDone = "true"));
})();
