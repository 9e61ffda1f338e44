// The side panel: a section's QRA table and charts, and the site's deposit statistics.
// Chart.js (global `Chart`, from static/vendor/) draws the charts.
import { formatNumber, formatRatio, formatRisk } from "./scale.js";

const charts = new Map();
const CLASS_COLORS = ["#4e79a7", "#f28e2b", "#e15759", "#76b7b2", "#59a14f", "#edc948", "#b07aa1", "#9c755f"];

function drawChart(id, config) {
  if (charts.has(id)) charts.get(id).destroy();
  const canvas = document.getElementById(id);
  const chart = new Chart(canvas, {
    ...config,
    options: {
      animation: false,
      responsive: true,
      maintainAspectRatio: false,
      plugins: { legend: { display: (config.data.datasets || []).length > 1, labels: { boxWidth: 12 } } },
      ...config.options,
    },
  });
  charts.set(id, chart);
  return chart;
}

function numberCell(row, field, value, text) {
  const td = row.insertCell();
  td.dataset.field = field;
  td.dataset.value = value === null || value === undefined ? "" : String(value);
  td.textContent = text;
  return td;
}

/** A value that may be a number or a {f: value} mapping (per number of fragments). */
function scalarOrMapping(value, format) {
  if (value === null || value === undefined) return { raw: null, text: "–" };
  if (typeof value === "number") return { raw: value, text: format(value) };
  const entries = Object.entries(value).filter(([, v]) => Number.isFinite(v));
  if (!entries.length) return { raw: null, text: "–" };
  const values = entries.map(([, v]) => v);
  const lo = Math.min(...values);
  const hi = Math.max(...values);
  const text = lo === hi ? format(lo) : `${format(lo)}–${format(hi)}`;
  return { raw: JSON.stringify(value), text, title: entries.map(([f, v]) => `f=${f}: ${format(v)}`).join(", ") };
}

function sortedFragments(mapping, { withZero = false } = {}) {
  return Object.keys(mapping || {})
    .map(Number)
    .filter((f) => Number.isFinite(f) && (withZero || f >= 1))
    .sort((a, b) => a - b);
}

function logAxis(title) {
  return { type: "logarithmic", title: { display: true, text: title } };
}

/**
 * Fill the section panel from one section of a QRA response.
 * `compare` (optional): {label, total, ratio} of the configuration it is compared with.
 */
export function renderSection(section, { configLabel, compare } = {}) {
  document.getElementById("panel-title").textContent = section.name;
  document.getElementById("panel-config").textContent = configLabel || "";
  const table = document.getElementById("qra-table");
  table.dataset.sectionId = section.section_id;
  const body = table.tBodies[0];
  body.replaceChildren();
  const classes = section.classes || [];
  for (const item of classes) {
    const row = body.insertRow();
    row.dataset.volumeClass = item.volume_class;
    const head = document.createElement("th");
    head.scope = "row";
    head.textContent = item.label;
    row.append(head);
    numberCell(row, "annual_frequency", item.annual_frequency, formatNumber(item.annual_frequency));
    const vulnerability = scalarOrMapping(item.vulnerability, (v) => formatNumber(v));
    const vCell = numberCell(row, "vulnerability", vulnerability.raw, vulnerability.text);
    if (vulnerability.title) vCell.title = vulnerability.title;
    numberCell(row, "reach_probability", item.reach_probability, formatNumber(item.reach_probability));
    const exposure = scalarOrMapping(item.exposure, (v) => formatNumber(v));
    const eCell = numberCell(row, "exposure", exposure.raw, exposure.text);
    if (exposure.title) eCell.title = exposure.title;
    numberCell(row, "risk", item.risk, formatRisk(item.risk));
    const ci = numberCell(row, "ci", "", `${formatRisk(item.ci_low, 1)} – ${formatRisk(item.ci_high, 1)}`);
    ci.dataset.ciLow = item.ci_low ?? "";
    ci.dataset.ciHigh = item.ci_high ?? "";
  }
  const total = document.getElementById("qra-total");
  total.dataset.risk = String(section.total_risk);
  total.textContent = formatRisk(section.total_risk);
  const totalCi = document.getElementById("qra-total-ci");
  totalCi.dataset.ciLow = section.ci_low ?? "";
  totalCi.dataset.ciHigh = section.ci_high ?? "";
  totalCi.textContent = `${formatRisk(section.ci_low, 1)} – ${formatRisk(section.ci_high, 1)}`;

  const compareText = document.getElementById("panel-compare");
  if (compare) {
    compareText.textContent = `${compare.label}: total ${formatRisk(compare.total)} /yr; ratio ${formatRatio(compare.ratio)}`;
    compareText.dataset.ratio = compare.ratio === null ? "" : String(compare.ratio);
    compareText.hidden = false;
  } else {
    compareText.textContent = "";
    compareText.hidden = true;
  }

  const labels = classes.map((c) => c.label);
  drawChart("chart-risk", {
    type: "bar",
    data: {
      labels,
      datasets: [{ label: "Risk (/yr)", data: classes.map((c) => (c.risk > 0 ? c.risk : null)), backgroundColor: "#d73027" }],
    },
    options: { scales: { y: logAxis("risk (/yr)") } },
  });

  const fragments = [...new Set(classes.flatMap((c) => sortedFragments(c.distribution)))].sort((a, b) => a - b);
  drawChart("chart-fragments", {
    type: "bar",
    data: {
      labels: fragments.map(String),
      datasets: classes.map((c, i) => ({
        label: c.label,
        data: fragments.map((f) => {
          const p = (c.distribution || {})[f];
          return p > 0 ? p : null;
        }),
        backgroundColor: CLASS_COLORS[i % CLASS_COLORS.length],
      })),
    },
    options: {
      scales: {
        x: { title: { display: true, text: "fragments reaching the section, f" } },
        y: logAxis("P(f) per event"),
      },
    },
  });

  const widthFragments = [...new Set(classes.flatMap((c) => sortedFragments(c.widths)))].sort((a, b) => a - b);
  drawChart("chart-width", {
    type: "line",
    data: {
      labels: widthFragments.map(String),
      datasets: classes.map((c, i) => ({
        label: c.label,
        data: widthFragments.map((f) => {
          const w = (c.widths || {})[f];
          return Number.isFinite(w) ? w : null;
        }),
        borderColor: CLASS_COLORS[i % CLASS_COLORS.length],
        backgroundColor: CLASS_COLORS[i % CLASS_COLORS.length],
        spanGaps: true,
      })),
    },
    options: {
      scales: {
        x: { title: { display: true, text: "fragments reaching the section, f" } },
        y: { beginAtZero: true, title: { display: true, text: "W_f (m)" } },
      },
    },
  });
}

function histogram(values, bins = 20) {
  const lo = Math.min(...values);
  const hi = Math.max(...values);
  const width = hi > lo ? (hi - lo) / bins : 1;
  const counts = new Array(bins).fill(0);
  for (const v of values) counts[Math.min(bins - 1, Math.floor((v - lo) / width))] += 1;
  return counts.map((count, i) => ({ from: lo + i * width, to: lo + (i + 1) * width, count }));
}

/** The site's deposit statistics from a deposits GeoJSON FeatureCollection. */
export function renderDeposits(collection, { configLabel } = {}) {
  document.getElementById("panel-title").textContent = "Deposits of the site";
  document.getElementById("panel-site-config").textContent = configLabel || "";
  const features = (collection && collection.features) || [];
  const volumes = features
    .map((f) => f.properties && f.properties.volume_m3)
    .filter((v) => Number.isFinite(v) && v > 0)
    .sort((a, b) => a - b);
  const runouts = features.map((f) => f.properties && f.properties.runout_m).filter((v) => Number.isFinite(v));
  const summary = document.getElementById("panel-site-summary");
  summary.dataset.deposits = String(features.length);
  summary.textContent = volumes.length
    ? `${features.length} deposited blocks and fragments; volume ${formatNumber(volumes[0])}–${formatNumber(volumes[volumes.length - 1])} m³` +
      (runouts.length ? `; runout ${formatNumber(Math.min(...runouts))}–${formatNumber(Math.max(...runouts))} m.` : ".")
    : "No deposits for this configuration.";

  // Cumulative distribution, thinned to at most ~300 points.
  const step = Math.max(1, Math.floor(volumes.length / 300));
  const points = [];
  for (let i = 0; i < volumes.length; i += step) points.push({ x: volumes[i], y: (i + 1) / volumes.length });
  if (volumes.length) points.push({ x: volumes[volumes.length - 1], y: 1 });
  drawChart("chart-rbsd", {
    type: "scatter",
    data: { datasets: [{ label: "RBSD", data: points, showLine: true, pointRadius: 0, borderColor: "#4e79a7" }] },
    options: {
      scales: {
        x: logAxis("block volume V (m³)"),
        y: { min: 0, max: 1, title: { display: true, text: "fraction ≤ V" } },
      },
    },
  });

  const bins = runouts.length ? histogram(runouts) : [];
  drawChart("chart-runout", {
    type: "bar",
    data: {
      labels: bins.map((b) => formatNumber((b.from + b.to) / 2, 3)),
      datasets: [{ label: "deposits", data: bins.map((b) => b.count), backgroundColor: "#59a14f" }],
    },
    options: {
      scales: {
        x: { title: { display: true, text: "runout (m)" } },
        y: { beginAtZero: true, title: { display: true, text: "number of deposits" } },
      },
    },
  });
}
