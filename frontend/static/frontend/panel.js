// The side panel: a section's QRA table and charts, and the site's deposit statistics.
// Chart.js (global `Chart`, from static/vendor/) draws the charts.
import {
  ACCEPTABILITY_LINES,
  acceptabilityLinesPlugin,
  countDecadeLabel,
  criterionPoints,
  decadeRange,
  FN_CRITERION,
  logAxis,
} from "./charts.js";
import { formatNumber, formatRatio, formatRisk, volumeLabel } from "./scale.js";

const charts = new Map();

function drawChart(id, config) {
  if (charts.has(id)) charts.get(id).destroy();
  const canvas = document.getElementById(id);
  const chart = new Chart(canvas, {
    ...config,
    options: {
      animation: false,
      responsive: true,
      maintainAspectRatio: false,
      ...config.options,
      plugins: {
        legend: { display: (config.data.datasets || []).length > 1, labels: { boxWidth: 12 } },
        ...(config.options && config.options.plugins),
      },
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

/** The class the fragment charts show: kept across sections and configurations. */
let fragmentsClass = null;
/** The section last drawn (the class picker redraws its fragment charts). */
let lastSection = null;

function fragmentRange(classes, field) {
  const all = classes.flatMap((c) => sortedFragments(c[field]));
  if (!all.length) return [];
  const hi = Math.max(...all);
  return Array.from({ length: hi }, (_, i) => i + 1); // every f from 1: gaps show as gaps
}

/** Fill the class picker of the fragment charts; returns the chosen class entry. */
function pickFragmentsClass(classes) {
  const select = document.getElementById("fragments-class");
  select.replaceChildren(
    ...classes.map((c) => {
      const option = document.createElement("option");
      option.value = String(c.volume_class);
      option.textContent = volumeLabel(c.label);
      return option;
    })
  );
  const ids = classes.map((c) => String(c.volume_class));
  if (!ids.includes(fragmentsClass)) {
    // the class that contributes most to the section's risk
    const top = classes.reduce((best, c) => ((c.risk || 0) > (best.risk || 0) ? c : best), classes[0]);
    fragmentsClass = top ? String(top.volume_class) : null;
  }
  select.value = fragmentsClass ?? "";
  select.disabled = classes.length < 2;
  return classes.find((c) => String(c.volume_class) === fragmentsClass) || null;
}

function drawFragmentCharts(item) {
  const classes = item ? [item] : [];
  const fragments = fragmentRange(classes, "distribution");
  const probabilities = fragments.map((f) => {
    const p = ((item && item.distribution) || {})[f];
    return p > 0 ? p : null;
  });
  const caption = document.getElementById("fragments-summary");
  caption.textContent = item
    ? `${volumeLabel(item.label)}: reach probability P(f ≥ 1) = ${formatNumber(item.reach_probability)}; ` +
      `up to ${fragments.length} fragment${fragments.length === 1 ? "" : "s"} per event.`
    : "";
  drawChart("chart-fragments", {
    type: "bar",
    data: {
      labels: fragments.map(String),
      datasets: [{ label: "P(f)", data: probabilities, backgroundColor: "#4e79a7", categoryPercentage: 0.9, barPercentage: 1 }],
    },
    options: {
      plugins: { legend: { display: false } },
      scales: {
        x: { title: { display: true, text: "fragments reaching the section, f" }, ticks: { maxRotation: 0, autoSkip: true, autoSkipPadding: 6 } },
        y: logAxis("P(f) per event", decadeRange(probabilities)),
      },
    },
  });

  const widthFragments = fragmentRange(classes, "widths");
  drawChart("chart-width", {
    type: "line",
    data: {
      labels: widthFragments.map(String),
      datasets: [
        {
          label: "W_f (m)",
          data: widthFragments.map((f) => {
            const w = ((item && item.widths) || {})[f];
            return Number.isFinite(w) ? w : null;
          }),
          borderColor: "#4e79a7",
          backgroundColor: "#4e79a7",
          pointRadius: 2,
          spanGaps: true,
        },
      ],
    },
    options: {
      plugins: { legend: { display: false } },
      scales: {
        x: { title: { display: true, text: "fragments reaching the section, f" }, ticks: { maxRotation: 0, autoSkip: true, autoSkipPadding: 6 } },
        y: { beginAtZero: true, title: { display: true, text: "W_f (m)" } },
      },
    },
  });
}

document.getElementById("fragments-class")?.addEventListener("change", (event) => {
  fragmentsClass = event.target.value;
  const classes = lastSection ? lastSection.classes || [] : [];
  drawFragmentCharts(classes.find((c) => String(c.volume_class) === fragmentsClass) || null);
});

/**
 * The 95 % interval of a class or section entry; nothing seen: "not reached in N releases:
 * < X /yr (95 %)" (an exact bound, ADR 0013), never "0 – 0". `prefix`: "" for the risk,
 * "individual_risk_" or "expected_fatalities_" for those quantities' fields.
 */
export function intervalText(entry, prefix = "") {
  if (entry.bounded) {
    return `not reached in ${entry.n_releases} releases: < ${formatRisk(entry[`${prefix}upper_bound`], 1)} /yr (95 %)`;
  }
  const low = entry[`${prefix}ci_low`];
  if (low === null || low === undefined) return "–";
  return `${formatRisk(low, 1)} – ${formatRisk(entry[`${prefix}ci_high`], 1)}`;
}

/** A class's risk as shown; with a fragment budget above its blocks, "lower bound (fragment budget)" (ADR 0010). */
function classRiskText(item) {
  const text = item.bounded ? `< ${formatRisk(item.upper_bound, 1)}` : formatRisk(item.risk);
  return item.lower_bound ? `${text}, lower bound (fragment budget)` : text;
}

/**
 * Fill the section panel from one section of a QRA response.
 * `compare` (optional): {label, total, ratio} of the configuration it is compared with.
 */
export function renderSection(section, { configLabel, compare, tripsPerYear = null } = {}) {
  lastSection = section;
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
    head.className = "class-label";
    head.textContent = item.label;
    head.title = volumeLabel(item.label);
    row.append(head);
    numberCell(row, "annual_frequency", item.annual_frequency, formatNumber(item.annual_frequency));
    const vulnerability = scalarOrMapping(item.vulnerability, (v) => formatNumber(v));
    const vCell = numberCell(row, "vulnerability", vulnerability.raw, vulnerability.text);
    if (vulnerability.title) vCell.title = vulnerability.title;
    numberCell(row, "reach_probability", item.reach_probability, formatNumber(item.reach_probability));
    const exposure = scalarOrMapping(item.exposure, (v) => formatNumber(v));
    const eCell = numberCell(row, "exposure", exposure.raw, exposure.text);
    if (exposure.title) eCell.title = exposure.title;
    numberCell(row, "risk", item.risk, classRiskText(item));
    const ci = numberCell(row, "ci", "", intervalText(item));
    ci.dataset.ciLow = item.ci_low ?? "";
    ci.dataset.ciHigh = item.ci_high ?? "";
  }
  const total = document.getElementById("qra-total");
  total.dataset.risk = String(section.total_risk);
  total.textContent = section.bounded ? `< ${formatRisk(section.upper_bound, 1)}` : formatRisk(section.total_risk);
  // a sum with a class a fragment budget biases low is a lower bound too
  if (classes.some((item) => item.lower_bound)) total.textContent += ", lower bound (fragment budget)";
  // the risk of one person (the quantity the 1e-4 / 1e-6 /yr criteria refer to)
  const individual = document.getElementById("qra-individual");
  individual.dataset.risk = String(section.individual_risk ?? "");
  individual.textContent = section.bounded
    ? `< ${formatRisk(section.individual_risk_upper_bound, 1)}`
    : formatRisk(section.individual_risk);
  const individualCi = document.getElementById("qra-individual-ci");
  if (individualCi) {
    individualCi.dataset.ciLow = section.individual_risk_ci_low ?? "";
    individualCi.dataset.ciHigh = section.individual_risk_ci_high ?? "";
    individualCi.textContent = intervalText(section, "individual_risk_");
  }
  showAcceptability(section.acceptability);
  document.getElementById("qra-individual-label").textContent =
    tripsPerYear === null
      ? "Annual individual risk"
      : `Annual individual risk (one person, ${tripsPerYear} trips/yr)`;
  const totalCi = document.getElementById("qra-total-ci");
  totalCi.dataset.ciLow = section.ci_low ?? "";
  totalCi.dataset.ciHigh = section.ci_high ?? "";
  totalCi.textContent = intervalText(section);

  const compareText = document.getElementById("panel-compare");
  if (compare) {
    compareText.textContent = `${compare.label}: total ${formatRisk(compare.total)} /yr; ratio ${formatRatio(compare.ratio)}`;
    compareText.dataset.ratio = compare.ratio === null ? "" : String(compare.ratio);
    compareText.hidden = false;
  } else {
    compareText.textContent = "";
    compareText.hidden = true;
  }

  const risks = classes.map((c) => (c.risk > 0 ? c.risk : null));
  drawChart("chart-risk", {
    type: "bar",
    data: {
      labels: classes.map((c) => c.label),
      datasets: [{ label: "Risk (/yr)", data: risks, backgroundColor: "#d73027" }],
    },
    options: {
      plugins: { legend: { display: false }, acceptabilityLines: { lines: ACCEPTABILITY_LINES } },
      scales: {
        x: { title: { display: true, text: "volume class (m³)" } },
        // the axis always spans both acceptability lines, so a bar is read against them
        y: logAxis("risk (/yr)", decadeRange(risks, [ACCEPTABILITY_LINES[0].value * 10, ACCEPTABILITY_LINES[1].value / 10])),
      },
    },
    plugins: [acceptabilityLinesPlugin],
  });

  drawFragmentCharts(pickFragmentsClass(classes));
}

/** F-N points below this annual frequency (/yr) are not drawn: far below any criterion, they
 * would only stretch the axis over dozens of decades. */
export const FN_FLOOR = 1e-10;

const FN_STYLES = {
  "fragmentation=1&fences=0": { label: "Fragmental, without fences", color: "#d73027" },
  "fragmentation=1&fences=1": { label: "Fragmental, with fences", color: "#f46d43" },
  "fragmentation=0&fences=0": { label: "Unfragmented, without fences", color: "#4e79a7" },
  "fragmentation=0&fences=1": { label: "Unfragmented, with fences", color: "#76b7b2" },
};

/**
 * The section's F-N curves (annual frequency F of events with N or more fatalities) from
 * GET /api/sections/<id>/qra/: the four configurations, the one on the map drawn bold.
 */
export function renderFnCurve(sectionQra, currentKey) {
  const datasets = [];
  const all = [];
  const status = document.getElementById("fn-summary");
  for (const entry of (sectionQra && sectionQra.configurations) || []) {
    const key = `fragmentation=${entry.configuration.fragmentation ? 1 : 0}&fences=${entry.configuration.fences ? 1 : 0}`;
    const style = FN_STYLES[key];
    const points = (entry.fn_curve || [])
      .filter((p) => p.annual_frequency >= FN_FLOOR)
      .map((p) => ({ x: p.fatalities, y: p.annual_frequency }));
    all.push(...points.map((p) => p.y));
    const current = key === currentKey;
    datasets.push({
      label: style.label,
      configKey: key,
      data: points,
      showLine: true,
      stepped: "before",
      borderColor: style.color,
      backgroundColor: style.color,
      borderWidth: current ? 3 : 1.5,
      borderDash: current ? [] : [5, 4],
      pointRadius: current ? 3 : 0,
      order: current ? 0 : 1,
    });
  }
  // log-log, as the report: N from 1 to the decade above the largest N (10 at least), the
  // reference lines across it and inside the F range
  const nMax = Math.max(10, ...datasets.flatMap((d) => d.data.map((p) => p.x)));
  const nTop = 10 ** Math.ceil(Math.log10(nMax) - 1e-9);
  for (const line of FN_CRITERION) {
    const points = criterionPoints(line, nTop);
    all.push(...points.map((p) => p.y));
    datasets.push({
      label: line.label,
      criterion: line.anchor,
      data: points,
      showLine: true,
      borderColor: line.color,
      backgroundColor: line.color,
      borderWidth: 1.25,
      borderDash: [6, 4],
      pointRadius: 0,
      order: 2,
    });
  }
  const current = datasets.find((d) => d.configKey === currentKey);
  const currentEntry = ((sectionQra && sectionQra.configurations) || []).find(
    (e) => `fragmentation=${e.configuration.fragmentation ? 1 : 0}&fences=${e.configuration.fences ? 1 : 0}` === currentKey
  );
  status.dataset.points = String(current ? current.data.length : 0);
  status.textContent = current && current.data.length
    ? `${current.label}: F(N ≥ 1) = ${formatRisk(current.data[0].y)} /yr (frequencies below ${formatRisk(FN_FLOOR, 0)} /yr not drawn).`
    : currentEntry && currentEntry.bounded
      ? `No release of this configuration reached the section in ${currentEntry.n_releases} releases: F(N ≥ 1) < ${formatRisk(currentEntry.upper_bound, 1)} /yr (95 %, ADR 0013).`
      : "No event of this configuration can cause a fatality.";
  drawChart("chart-fn", {
    type: "scatter",
    data: { datasets },
    options: {
      plugins: { legend: { display: true, position: "bottom", labels: { boxWidth: 12, font: { size: 11 } } } },
      scales: {
        x: {
          ...logAxis("fatalities N", { min: 1, max: nTop }),
          ticks: { callback: (value) => countDecadeLabel(Number(value)), autoSkip: false, maxRotation: 0 },
        },
        y: logAxis("F(≥ N) (/yr)", decadeRange(all)),
      },
    },
  });
}

/** The site's deposit statistics: the weighted curves of every release
 * (/api/sites/<id>/deposit-statistics/), not the sample of points the map draws. */
export function renderDeposits(stats, { configLabel } = {}) {
  document.getElementById("panel-title").textContent = "Deposits of the site";
  document.getElementById("panel-site-config").textContent = configLabel || "";
  const rbsd = (stats && stats.rbsd) || [];
  const runout = (stats && stats.runout) || [];
  const summary = document.getElementById("panel-site-summary");
  summary.dataset.releases = String((stats && stats.releases) || 0);
  summary.textContent = rbsd.length
    ? `${formatNumber(stats.fragments)} fragments deposited (weighted), ${formatNumber(stats.volume_m3)} m³, ` +
      `from all ${stats.releases} releases; largest runout ${formatNumber(stats.max_runout_m)} m.`
    : "No deposits for this configuration.";
  drawChart("chart-rbsd", {
    type: "scatter",
    data: { datasets: [{ label: "RBSD", data: rbsd.map(([x, y]) => ({ x, y })), showLine: true, stepped: "after", pointRadius: 0, borderColor: "#4e79a7" }] },
    options: {
      scales: {
        x: logAxis("block volume V (m³)", decadeRange(rbsd.map(([x]) => x))),
        y: { min: 0, max: 1, title: { display: true, text: "share ≥ V" } },
      },
    },
  });
  drawChart("chart-runout", {
    type: "scatter",
    data: { datasets: [{ label: "runout", data: [{ x: 0, y: 1 }, ...runout.map(([x, y]) => ({ x, y }))], showLine: true, pointRadius: 0, borderColor: "#59a14f" }] },
    options: {
      scales: {
        x: { type: "linear", min: 0, title: { display: true, text: "runout x (m)" } },
        y: { min: 0, max: 1, title: { display: true, text: "share beyond x" } },
      },
    },
  });
}

/**
 * The section's individual-risk interval against the site's lines (the QRA's
 * ``acceptability``: zone, text, lower_line, upper_line; risk.qra.acceptability).
 */
function showAcceptability(acceptability) {
  const cell = document.getElementById("qra-acceptability");
  if (!cell) return;
  const label = document.getElementById("qra-acceptability-label");
  if (!acceptability) {
    cell.dataset.zone = "";
    cell.textContent = "";
    return;
  }
  cell.dataset.zone = acceptability.zone;
  cell.textContent = acceptability.text;
  label.textContent = `Against the lines ${formatRisk(acceptability.lower_line, 0)} and ${formatRisk(acceptability.upper_line, 0)} /yr`;
  label.title = "The individual risk's 95 % interval (one person) against the site's lines; simulation uncertainty only, the inputs as given";
  cell.title =
    acceptability.level === null || acceptability.level === undefined
      ? ""
      : `right with at least ${Math.round(acceptability.level * 1000) / 10} % (the interval's miss, and the exact bounds of ${acceptability.unresolved_parts} class(es) seen fewer than 10 times)`;
}
