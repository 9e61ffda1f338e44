// The legends: the section colour scale (risk or ratio) and one entry per layer on the map.
import { $, layers, state, trajectoriesDescription } from "./context.js";
import { h } from "./dom.js";
import {
  cssGradient,
  formatNumber,
  NO_RISK_COLOR,
  RATIO_COLORS,
  RATIO_DECADES,
  RATIO_INFINITE_COLOR,
  RATIO_ZERO_COLOR,
  RISK_COLORS,
  RISK_DECADES,
  RISK_THRESHOLDS,
  ZONE_STYLES,
} from "./scale.js";
import {
  areaSymbol,
  circleSymbol,
  DEPOSIT_COLOR,
  FENCE_STYLES,
  legendItem,
  lineSymbol,
  SOURCE_STYLE,
  TRAJECTORY_STYLE,
} from "./symbols.js";

/** The legend of the "lines" mode: one swatch per side of the site's lines. */
function renderZoneLegend(box) {
  const lines = state.lines;
  const title = h(
    "p",
    { class: "legend-title" },
    lines
      ? `Individual risk (one person, 95 % CI) against the lines ${lines[0]} and ${lines[1]} /yr, per section; simulation uncertainty only (inputs as given)`
      : "Individual risk (one person, 95 % CI) against the site's lines, per section; simulation uncertainty only (inputs as given)"
  );
  const notes = h("ul", { class: "legend-notes" });
  for (const style of ZONE_STYLES) {
    notes.append(h("li", { dataset: { zone: style.zone } }, h("span", { class: "swatch", "aria-hidden": "true", style: { background: style.color } }), style.label));
  }
  notes.append(h("li", { dataset: { zone: "unknown" } }, h("span", { class: "swatch", "aria-hidden": "true", style: { background: NO_RISK_COLOR } }), "unknown: no interval"));
  box.append(title, notes);
}

export function renderLegend() {
  const box = $("section-legend");
  box.replaceChildren();
  if (state.mode === "lines") {
    renderZoneLegend(box);
    return;
  }
  const bar = document.createElement("div");
  bar.className = "legend-bar";
  const ticks = document.createElement("div");
  ticks.className = "legend-ticks";
  const position = (x, stops) => ((x - stops[0]) / (stops[stops.length - 1] - stops[0])) * 100;
  const tick = (left, text, className = "") => {
    const span = document.createElement("span");
    span.className = `legend-tick ${className}`;
    span.style.left = `${left}%`;
    span.textContent = text;
    return span;
  };
  const title = document.createElement("p");
  title.className = "legend-title";
  if (state.mode === "risk") {
    // the colours show the section's risk to all its visitors (total_risk); the marks are the
    // criteria of individual risk, to read against a section's individual risk (its panel)
    title.textContent = "Section risk, all visitors (/yr), log scale; marks: individual-risk criteria";
    bar.style.background = cssGradient(RISK_COLORS);
    for (const decade of RISK_DECADES) ticks.append(tick(position(decade, RISK_DECADES), `1e${decade}`));
    for (const threshold of RISK_THRESHOLDS) {
      const left = position(Math.log10(threshold.value), RISK_DECADES);
      const mark = document.createElement("span");
      mark.className = "legend-threshold";
      mark.style.left = `${left}%`;
      mark.title = `${threshold.label} (annual individual risk: compare with a section's panel)`;
      mark.dataset.threshold = String(threshold.value);
      bar.append(mark);
    }
  } else {
    title.textContent =
      state.mode === "ratio-fragmentation"
        ? `Risk ratio fragmental / unfragmented (${state.fences ? "with" : "without"} fences)`
        : `Risk ratio with / without fences (${state.fragmentation ? "fragmental" : "unfragmented"})`;
    bar.style.background = cssGradient(RATIO_COLORS);
    for (const decade of RATIO_DECADES) {
      if (Number.isInteger(decade)) ticks.append(tick(position(decade, RATIO_DECADES), `×${10 ** decade}`));
    }
  }
  const notes = document.createElement("ul");
  notes.className = "legend-notes";
  if (state.mode === "risk") {
    for (const threshold of RISK_THRESHOLDS) {
      notes.append(h("li", {}, h("span", { class: "threshold-mark", "aria-hidden": "true" }), threshold.label));
    }
  }
  if (state.mode !== "risk") {
    const [numerator, denominator] =
      state.mode === "ratio-fragmentation" ? ["fragmental", "unfragmented"] : ["with fences", "without fences"];
    notes.append(
      h("li", { dataset: { ratio: "0" } }, h("span", { class: "swatch", "aria-hidden": "true", style: { background: RATIO_ZERO_COLOR } }), `×0: reduced to 0 (${numerator}: no risk)`),
      h("li", { dataset: { ratio: "inf" } }, h("span", { class: "swatch", "aria-hidden": "true", style: { background: RATIO_INFINITE_COLOR } }), `∞: ${denominator}: no risk; ${numerator}: a risk`)
    );
  }
  notes.append(
    h(
      "li",
      {},
      h("span", { class: "swatch", "aria-hidden": "true", style: { background: NO_RISK_COLOR } }),
      state.mode === "risk" ? "not reached (risk below its exact bound, see the section)" : "nothing to compare (0 / 0)"
    )
  );
  box.append(title, bar, ticks, notes);
}

/** One entry per layer on the map, with the symbol the map draws. */
export function renderLayerLegend() {
  const list = $("layer-legend");
  if (!list) return;
  const items = [];
  if ($("layer-sections").checked) {
    items.push(legendItem("sections", lineSymbol({ color: NO_RISK_COLOR, weight: 6 }), "Trail section, coloured by the scale above, on a dark outline; white ticks mark where sections meet; names shown when zoomed in; select one for its QRA"));
  }
  if ($("layer-sources").checked) {
    items.push(legendItem("sources", areaSymbol(SOURCE_STYLE), "Source area (where blocks are released)", { fill: SOURCE_STYLE.fillColor, stroke: SOURCE_STYLE.color }));
  }
  if ($("layer-fences").checked && state.hasFences) {
    items.push(
      legendItem("fences", lineSymbol(FENCE_STYLES.on), "Fence in place (configuration with fences)", { stroke: FENCE_STYLES.on.color, active: String(state.fences) }),
      legendItem("fences", lineSymbol(FENCE_STYLES.off), "Fence, not in place (results without fences)", { stroke: FENCE_STYLES.off.color, active: String(!state.fences) })
    );
  }
  if ($("layer-deposits").checked) {
    items.push(
      legendItem("deposits", circleSymbol(DEPOSIT_COLOR, 5), "Deposit: a stopped block or fragment, size by volume", { fill: DEPOSIT_COLOR }),
      legendItem("deposits", circleSymbol("#807dba", 8, "12"), "Cluster of deposits (the number inside); zoom in to split")
    );
  }
  if (state.trajectoriesUrl && $("layer-trajectories").checked) {
    items.push(legendItem("trajectories", lineSymbol({ ...TRAJECTORY_STYLE, weight: 2, opacity: 0.8 }), `Simulated trajectory: ${trajectoriesDescription()}`, { stroke: TRAJECTORY_STYLE.color }));
  }
  if (state.raster) {
    const legend = state.raster.meta.legend;
    items.push(
      legendItem(
        "raster",
        h("span", { class: "symbol symbol-ramp", "aria-hidden": "true", style: { background: cssGradient(legend.colors || ["#ffffff", "#000000"]) } }),
        `${legend.label} (${legend.unit}): scale under "Scenario layers"`
      )
    );
  }
  if (layers.hillshade && $("layer-hillshade").checked) {
    const legend = state.hillshadeLegend || {};
    items.push(
      legendItem(
        "hillshade",
        h("span", { class: "symbol symbol-ramp", "aria-hidden": "true", style: { background: "linear-gradient(to right, #000000, #ffffff)" } }),
        `Hillshade of the DEM (elevation ${formatNumber(legend.min, 4)}–${formatNumber(legend.max, 4)} m)`
      )
    );
  }
  if (layers.tiles && $("layer-tiles").checked) {
    items.push(legendItem("tiles", h("span", { class: "symbol symbol-tiles", "aria-hidden": "true" }), "Base map tiles"));
  }
  list.replaceChildren(...items);
}
