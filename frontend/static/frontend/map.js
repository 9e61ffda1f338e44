// The risk map of one site: Leaflet (global `L`, served from static/vendor/), the REST API
// and the map images of /maps/. Nothing is requested from any other host unless the
// optional production tile URL (settings.ROCKRISK_TILE_URL) is configured.
import { ApiError, getJSON, pageConfig, postJSON } from "./api.js";
import { h, infoNode, svg } from "./dom.js";
import { renderDeposits, renderFnCurve, renderSection } from "./panel.js";
import {
  NO_RISK_COLOR,
  RATIO_COLORS,
  RATIO_DECADES,
  RISK_COLORS,
  RISK_DECADES,
  RISK_THRESHOLDS,
  cssGradient,
  formatNumber,
  formatRatio,
  formatRisk,
  ratioColor,
  riskColor,
  riskRatio,
} from "./scale.js";

const config = pageConfig();
const $ = (id) => document.getElementById(id);

const state = {
  fences: false,
  fragmentation: true,
  mode: "risk", // "risk" | "ratio-fragmentation" | "ratio-fences"
  qra: new Map(), // "fragmentation=1&fences=0" -> Promise of the QRA response
  deposits: new Map(), // same keys -> Promise of a FeatureCollection
  sectionLayers: new Map(), // section id -> Leaflet path
  sectionNames: new Map(),
  selected: null, // section id shown in the panel
  panel: null, // "section" | "site" | null
  rasters: null, // /maps/sites/<id>/rasters.json
  rasterLayer: null,
  depositLayer: null,
  recolourToken: 0,
  rasterToken: 0,
  raster: null, // {meta, scenario, kind} of the raster on the map
  trajectories: new Map(), // "<config>&volume_class=<id>" -> Promise of a FeatureCollection
  trajectoriesToken: 0,
  sectionQra: new Map(), // section id -> Promise of GET /api/sections/<id>/qra/
  hillshadeLegend: null,
  hasFences: false,
  exports: null, // GET /api/sites/<id>/exports/
};

// --- configuration keys ---------------------------------------------------------------------
function configKey(fragmentation, fences) {
  return `fragmentation=${fragmentation ? 1 : 0}&fences=${fences ? 1 : 0}`;
}

function configLabel(fragmentation, fences) {
  return `${fragmentation ? "Fragmental" : "Unfragmented"}, ${fences ? "with fences" : "without fences"}`;
}

function loadQra(fragmentation, fences) {
  const key = configKey(fragmentation, fences);
  if (!state.qra.has(key)) {
    const promise = getJSON(config.api.qra, { fragmentation: fragmentation ? 1 : 0, fences: fences ? 1 : 0 });
    promise.catch(() => state.qra.delete(key)); // retry on the next switch
    state.qra.set(key, promise);
  }
  return state.qra.get(key);
}

/** The volume class chosen for rasters and deposits (a large site has too many deposits to
 * draw all classes at once). */
function scenarioClass() {
  return $("scenario-class").value;
}

function loadDeposits(fragmentation, fences, volumeClass = scenarioClass()) {
  const key = `${configKey(fragmentation, fences)}&volume_class=${volumeClass}`;
  if (!state.deposits.has(key)) {
    const params = { fragmentation: fragmentation ? 1 : 0, fences: fences ? 1 : 0 };
    if (volumeClass) params.volume_class = volumeClass;
    const promise = getJSON(config.api.deposits, params);
    promise.catch(() => state.deposits.delete(key));
    state.deposits.set(key, promise);
  }
  return state.deposits.get(key);
}

/** The two configurations compared in a ratio mode: [numerator, denominator]. */
function comparedConfigs() {
  if (state.mode === "ratio-fragmentation") {
    return [
      { fragmentation: true, fences: state.fences },
      { fragmentation: false, fences: state.fences },
    ];
  }
  return [
    { fragmentation: state.fragmentation, fences: true },
    { fragmentation: state.fragmentation, fences: false },
  ];
}

function sectionsById(qra) {
  return new Map((qra.sections || []).map((s) => [String(s.section_id), s]));
}

// --- messages ---------------------------------------------------------------------------------
function showMessage(text) {
  const box = $("map-message");
  box.textContent = text || "";
  box.hidden = !text;
}

function describeError(error) {
  if (error instanceof ApiError) {
    if (error.status === 404) return "No stored results for this configuration yet.";
    return `The server answered ${error.status}${error.detail ? `: ${error.detail}` : ""}.`;
  }
  return String(error && error.message ? error.message : error);
}

// --- loading indicator: one counter of what is in flight, shown over the map ------------------
const pending = new Map(); // label -> count

/** Show "Loading <label>…" until the returned function is called (once). */
function beginLoading(label) {
  pending.set(label, (pending.get(label) || 0) + 1);
  renderLoading();
  let done = false;
  return () => {
    if (done) return;
    done = true;
    const left = (pending.get(label) || 1) - 1;
    if (left) pending.set(label, left);
    else pending.delete(label);
    renderLoading();
  };
}

/** `await tracked("sections", promise)`: the promise, with the indicator on meanwhile. */
function tracked(label, promise) {
  const done = beginLoading(label);
  return Promise.resolve(promise).finally(done);
}

function renderLoading() {
  const box = $("map-loading");
  const labels = [...pending.keys()];
  box.hidden = labels.length === 0;
  box.dataset.pending = labels.join(",");
  box.setAttribute("aria-busy", String(labels.length > 0));
  $("map-loading-text").textContent = labels.length ? `Loading ${labels.join(", ")}…` : "";
}

// --- the map ------------------------------------------------------------------------------------
const map = L.map("map", { zoomSnap: 0.25, keyboard: true, maxZoom: 21, minZoom: 8 });
map.attributionControl.setPrefix("Leaflet");
for (const [name, zIndex] of [["base", 250], ["rasters", 350], ["sections", 450]]) {
  map.createPane(name).style.zIndex = String(zIndex);
}
map.getPane("base").style.pointerEvents = "none";
map.getPane("rasters").style.pointerEvents = "none";
L.control.scale({ imperial: false, maxWidth: 160, position: "bottomleft" }).addTo(map);

let hillshadeLayer = null;
let tileLayer = null;
const sourcesLayer = L.featureGroup();
const fencesLayer = L.featureGroup();
const sectionsLayer = L.featureGroup();
const trajectoriesLayer = L.featureGroup();

function fitTo(bounds) {
  if (bounds) map.fitBounds(bounds, { padding: [12, 12] });
}

async function loadBase(site) {
  let bounds = site && site.bounds_wgs84;
  try {
    const hillshade = await getJSON(config.maps.hillshade);
    hillshadeLayer = L.imageOverlay(hillshade.url, hillshade.bounds, {
      pane: "base",
      alt: "Hillshade of the site's elevation model",
      className: "hillshade",
      interactive: false,
    }).addTo(map);
    bounds = bounds || hillshade.bounds;
    state.hillshadeLegend = hillshade.legend;
    map.attributionControl.addAttribution(
      `Hillshade of the site DEM (${formatNumber(hillshade.legend.min, 4)}–${formatNumber(hillshade.legend.max, 4)} m)`
    );
  } catch (error) {
    showMessage(`No hillshade: ${describeError(error)}`);
  }
  if (config.tile_url) {
    // Production only (settings.ROCKRISK_TILE_URL): tiles under a translucent hillshade.
    $("layer-tiles-label").hidden = false;
    $("layer-tiles").checked = true;
    tileLayer = L.tileLayer(config.tile_url, { maxZoom: 21, maxNativeZoom: 19, attribution: "Base map" });
    setTiles(true);
  }
  fitTo(bounds);
}

function setTiles(on) {
  if (!tileLayer) return;
  if (on) tileLayer.addTo(map);
  else map.removeLayer(tileLayer);
  if (hillshadeLayer) hillshadeLayer.setOpacity(on ? 0.55 : 1);
}

function featureId(feature) {
  return String(feature.id ?? (feature.properties && feature.properties.id));
}

/** Make a vector feature reachable with Tab; Enter or Space opens its popup. */
function keyboardPopup(layer, label) {
  const el = layer.getElement();
  if (!el) return;
  el.setAttribute("tabindex", "0");
  el.setAttribute("role", "button");
  el.setAttribute("aria-label", label);
  el.addEventListener("keydown", (event) => {
    if (event.key === "Enter" || event.key === " ") {
      event.preventDefault();
      layer.openPopup();
    }
  });
}

/** The symbols of the vector layers: the map and the legend both draw from these. */
const SOURCE_STYLE = { color: "#7b3f00", weight: 1.5, fillColor: "#c07a3a", fillOpacity: 0.35 };
const FENCE_STYLES = {
  on: { color: "#111111", weight: 4, opacity: 0.95, dashArray: null },
  off: { color: "#555555", weight: 3, opacity: 0.6, dashArray: "6 6" },
};
const TRAJECTORY_STYLE = { color: "#2b5c8a", weight: 1, opacity: 0.5 };
/** Deposits: purple, a hue that none of the risk colours uses (app.css has the same). */
const DEPOSIT_COLOR = "#6a51a3";

function addSources(collection) {
  L.geoJSON(collection, {
    style: SOURCE_STYLE,
    pointToLayer: (feature, latlng) =>
      L.circleMarker(latlng, { radius: 6, color: SOURCE_STYLE.color, weight: 2, fillColor: SOURCE_STYLE.fillColor, fillOpacity: 0.8 }),
    onEachFeature: (feature, layer) => {
      const p = feature.properties || {};
      layer.bindPopup(infoNode(p.name || "Source area", [["weight", formatNumber(p.weight)]], { dataset: { sourceId: featureId(feature) } }));
      layer.bindTooltip(() => h("span", {}, `Source area: ${p.name || ""}`), { sticky: true });
      layer.on("add", () => {
        if (!layer.getElement()) return;
        layer.getElement().setAttribute("data-source-id", featureId(feature));
        keyboardPopup(layer, `Source area ${p.name || ""}`);
      });
    },
  }).eachLayer((layer) => sourcesLayer.addLayer(layer));
}

function fenceStyle() {
  return state.fences ? FENCE_STYLES.on : FENCE_STYLES.off;
}

function addFences(collection) {
  state.hasFences = (collection.features || []).length > 0;
  L.geoJSON(collection, {
    style: fenceStyle,
    onEachFeature: (feature, layer) => {
      const p = feature.properties || {};
      layer.bindPopup(
        infoNode(
          p.name || "Fence",
          [
            ["capacity", `${formatNumber(p.capacity_kj)} kJ`],
            ["height", `${formatNumber(p.height_m)} m`],
          ],
          { dataset: { fenceId: featureId(feature) } }
        )
      );
      layer.bindTooltip(() => h("span", {}, `Fence: ${p.name || ""}`), { sticky: true });
      layer.on("add", () => {
        const el = layer.getElement();
        if (!el) return;
        el.setAttribute("data-fence-id", featureId(feature));
        el.setAttribute("data-capacity-kj", String(p.capacity_kj));
        el.setAttribute("data-height-m", String(p.height_m));
        keyboardPopup(layer, `Fence ${p.name || ""}`);
      });
    },
  }).eachLayer((layer) => fencesLayer.addLayer(layer));
}

function selectSection(id) {
  state.selected = String(id);
  state.panel = "section";
  for (const [sid, layer] of state.sectionLayers) {
    const el = layer.getElement();
    if (el) el.classList.toggle("is-selected", sid === state.selected);
  }
  for (const button of document.querySelectorAll("#section-list button")) {
    button.setAttribute("aria-pressed", String(button.dataset.sectionId === state.selected));
  }
  updatePanel();
}

function addSections(collection) {
  const list = $("section-list");
  list.replaceChildren();
  L.geoJSON(collection, {
    pane: "sections",
    style: { color: NO_RISK_COLOR, weight: 7, opacity: 0.95, lineCap: "round" },
    onEachFeature: (feature, layer) => {
      const id = featureId(feature);
      const name = (feature.properties && feature.properties.name) || `Section ${id}`;
      state.sectionLayers.set(id, layer);
      state.sectionNames.set(id, name);
      layer.bindTooltip(sectionTooltip(id, "…"), { sticky: true });
      layer.on("click", () => selectSection(id));
      layer.on("add", () => {
        const el = layer.getElement();
        el.setAttribute("data-section-id", id);
        el.setAttribute("tabindex", "0");
        el.setAttribute("role", "button");
        el.setAttribute("aria-label", `Trail section ${name}`);
        el.addEventListener("keydown", (event) => {
          if (event.key === "Enter" || event.key === " ") {
            event.preventDefault();
            selectSection(id);
          }
        });
      });
      const item = document.createElement("li");
      const button = document.createElement("button");
      button.type = "button";
      button.className = "section-button";
      button.dataset.sectionId = id;
      button.setAttribute("aria-pressed", "false");
      button.append(
        h("span", { class: "swatch", "aria-hidden": "true" }),
        h("span", { class: "name" }, name),
        h("span", { class: "value" })
      );
      button.addEventListener("click", () => {
        selectSection(id);
        const bounds = layer.getBounds();
        if (bounds.isValid()) map.fitBounds(bounds, { maxZoom: map.getZoom(), padding: [40, 40] });
      });
      item.append(button);
      list.append(item);
    },
  }).eachLayer((layer) => sectionsLayer.addLayer(layer));
}

/** A section's tooltip: its name and value, as text. */
function sectionTooltip(id, text) {
  return h("span", { class: "section-tooltip", dataset: { sectionId: id } }, h("span", { class: "name" }, state.sectionNames.get(id) || ""), `: ${text}`);
}

// --- colouring --------------------------------------------------------------------------------
function setSectionAppearance(id, { color, risk, ratio, text }) {
  const layer = state.sectionLayers.get(id);
  if (layer) {
    layer.setStyle({ color });
    const el = layer.getElement();
    if (el) {
      el.dataset.color = color;
      el.dataset.risk = risk === null || risk === undefined ? "" : String(risk);
      if (ratio === undefined) delete el.dataset.ratio;
      else el.dataset.ratio = ratio === null ? "" : String(ratio);
      el.dataset.config = configKey(state.fragmentation, state.fences);
      el.dataset.mode = state.mode;
    }
    layer.setTooltipContent(sectionTooltip(id, text));
  }
  const button = document.querySelector(`#section-list button[data-section-id="${id}"]`);
  if (button) {
    button.querySelector(".swatch").style.background = color;
    button.querySelector(".value").textContent = text;
    button.dataset.risk = risk === null || risk === undefined ? "" : String(risk);
  }
}

async function recolour() {
  const token = ++state.recolourToken;
  document.body.dataset.loading = "true";
  const done = beginLoading("risk");
  try {
    const current = await loadQra(state.fragmentation, state.fences);
    let compared = null;
    if (state.mode !== "risk") {
      const [a, b] = comparedConfigs();
      compared = await Promise.all([loadQra(a.fragmentation, a.fences), loadQra(b.fragmentation, b.fences)]);
    }
    if (token !== state.recolourToken) return; // a newer switch won
    showMessage("");
    const byId = sectionsById(current);
    const numerators = compared && sectionsById(compared[0]);
    const denominators = compared && sectionsById(compared[1]);
    for (const id of state.sectionLayers.keys()) {
      const section = byId.get(id);
      const risk = section ? section.total_risk : null;
      if (state.mode === "risk") {
        setSectionAppearance(id, { color: riskColor(risk), risk, text: `${formatRisk(risk)} /yr` });
      } else {
        const num = numerators.get(id);
        const den = denominators.get(id);
        const ratio = num && den ? riskRatio(num.total_risk, den.total_risk) : null;
        setSectionAppearance(id, { color: ratioColor(ratio), risk, ratio, text: formatRatio(ratio) });
      }
    }
    const total = $("site-total");
    total.dataset.risk = String(current.total_risk);
    total.textContent = formatRisk(current.total_risk);
    const totalCi = $("site-total-ci");
    totalCi.dataset.ciLow = current.ci_low ?? "";
    totalCi.dataset.ciHigh = current.ci_high ?? "";
    totalCi.textContent =
      current.ci_low === null || current.ci_low === undefined
        ? ""
        : ` (95 % CI ${formatRisk(current.ci_low, 1)} – ${formatRisk(current.ci_high, 1)})`;
    document.body.dataset.config = configKey(state.fragmentation, state.fences);
    document.body.dataset.mode = state.mode;
    updatePanel();
  } catch (error) {
    if (token !== state.recolourToken) return;
    for (const id of state.sectionLayers.keys()) setSectionAppearance(id, { color: NO_RISK_COLOR, risk: null, text: "no result" });
    showMessage(describeError(error));
  } finally {
    done();
    if (token === state.recolourToken) document.body.dataset.loading = "false";
  }
  renderLegend();
}

function renderLegend() {
  const box = $("section-legend");
  box.replaceChildren();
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
    title.textContent = "Annual individual risk (/yr), log scale";
    bar.style.background = cssGradient(RISK_COLORS);
    for (const decade of RISK_DECADES) ticks.append(tick(position(decade, RISK_DECADES), `1e${decade}`));
    for (const threshold of RISK_THRESHOLDS) {
      const left = position(Math.log10(threshold.value), RISK_DECADES);
      const mark = document.createElement("span");
      mark.className = "legend-threshold";
      mark.style.left = `${left}%`;
      mark.title = threshold.label;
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
  notes.append(
    h(
      "li",
      {},
      h("span", { class: "swatch", "aria-hidden": "true", style: { background: NO_RISK_COLOR } }),
      state.mode === "risk" ? "not reached (risk 0)" : "nothing to compare (0 / 0)"
    )
  );
  box.append(title, bar, ticks, notes);
}

// --- panel ---------------------------------------------------------------------------------------
function openPanel(kind) {
  const panel = $("panel");
  panel.hidden = false;
  $("panel-section").hidden = kind !== "section";
  $("panel-site").hidden = kind !== "site";
  document.body.classList.add("panel-open");
  map.invalidateSize();
}

function closePanel() {
  state.panel = null;
  state.selected = null;
  $("panel").hidden = true;
  document.body.classList.remove("panel-open");
  for (const layer of state.sectionLayers.values()) {
    const el = layer.getElement();
    if (el) el.classList.remove("is-selected");
  }
  map.invalidateSize();
}

function loadSectionQra(id) {
  if (!state.sectionQra.has(id)) {
    const promise = getJSON(config.api.section_qra.replace("{id}", id));
    promise.catch(() => state.sectionQra.delete(id));
    state.sectionQra.set(id, promise);
  }
  return state.sectionQra.get(id);
}

async function updatePanel() {
  if (state.panel === "section" && state.selected !== null) {
    const id = state.selected;
    const done = beginLoading("section");
    try {
      const current = await loadQra(state.fragmentation, state.fences);
      const section = sectionsById(current).get(id);
      if (state.selected !== id || state.panel !== "section") return;
      if (!section) {
        openPanel("section");
        $("panel-title").textContent = state.sectionNames.get(id) || "Section";
        $("panel-config").textContent = "No result for this section.";
        return;
      }
      let compare = null;
      if (state.mode !== "risk") {
        const [a, b] = comparedConfigs();
        const isNumerator = a.fragmentation === state.fragmentation && a.fences === state.fences;
        const other = isNumerator ? b : a;
        const otherSection = sectionsById(await loadQra(other.fragmentation, other.fences)).get(id);
        const [num, den] = isNumerator ? [section, otherSection] : [otherSection, section];
        compare = {
          label: configLabel(other.fragmentation, other.fences),
          total: otherSection ? otherSection.total_risk : null,
          ratio: num && den ? riskRatio(num.total_risk, den.total_risk) : null,
        };
      }
      openPanel("section");
      renderSection(section, { configLabel: configLabel(state.fragmentation, state.fences), compare });
      $("panel").dataset.sectionId = id;
      renderSectionDownloads(id);
      // the F-N curve comes from the section's own QRA (all four configurations)
      $("fn-summary").textContent = "Loading the F-N curve…";
      $("fn-summary").dataset.config = "";
      const sectionQra = await loadSectionQra(id);
      if (state.selected !== id || state.panel !== "section") return;
      const key = configKey(state.fragmentation, state.fences);
      renderFnCurve(sectionQra, key);
      $("fn-summary").dataset.config = key;
      $("fn-summary").dataset.sectionId = id;
    } catch (error) {
      showMessage(describeError(error));
    } finally {
      done();
    }
  } else if (state.panel === "site") {
    const done = beginLoading("deposit statistics");
    try {
      const deposits = await loadDeposits(state.fragmentation, state.fences);
      if (state.panel !== "site") return;
      openPanel("site");
      const classLabel = $("scenario-class").selectedOptions[0]?.textContent || "";
      renderDeposits(deposits, { configLabel: `${configLabel(state.fragmentation, state.fences)}; volume class ${classLabel}` });
    } catch (error) {
      showMessage(describeError(error));
    } finally {
      done();
    }
  }
}

// --- deposits -----------------------------------------------------------------------------------
/** Cluster icons in three violet tones by the number of deposits (text as a text node). */
function depositClusterIcon(cluster) {
  const count = cluster.getChildCount();
  const size = count < 10 ? "small" : count < 100 ? "medium" : "large";
  const px = { small: 30, medium: 36, large: 44 }[size];
  return L.divIcon({
    html: h("span", {}, String(count)),
    className: `marker-cluster deposit-cluster deposit-cluster-${size}`,
    iconSize: L.point(px, px),
  });
}

async function refreshDeposits() {
  if (state.depositLayer) {
    map.removeLayer(state.depositLayer);
    state.depositLayer = null;
  }
  renderLayerLegend();
  if (!$("layer-deposits").checked) return;
  const done = beginLoading("deposits");
  try {
    const collection = await loadDeposits(state.fragmentation, state.fences);
    if (!$("layer-deposits").checked) return;
    const volumes = (collection.features || []).map((f) => f.properties.volume_m3).filter((v) => v > 0);
    const lo = Math.cbrt(Math.min(...volumes));
    const hi = Math.cbrt(Math.max(...volumes));
    const group = L.markerClusterGroup({
      chunkedLoading: true,
      showCoverageOnHover: false,
      maxClusterRadius: 40,
      iconCreateFunction: depositClusterIcon,
    });
    const markers = [];
    for (const feature of collection.features || []) {
      const [lon, lat] = feature.geometry.coordinates;
      const p = feature.properties || {};
      const size = Math.round(6 + (hi > lo ? ((Math.cbrt(p.volume_m3) - lo) / (hi - lo)) * 16 : 4));
      // the icon's box is the dot: Leaflet sizes it (CSSOM), the stylesheet colours it
      const icon = L.divIcon({ className: "deposit-icon", html: "", iconSize: [size, size] });
      const marker = L.marker([lat, lon], { icon, keyboard: false, title: `${formatNumber(p.volume_m3)} m³` });
      marker.bindPopup(() =>
        infoNode("Deposit", [
          ["volume", `${formatNumber(p.volume_m3)} m³`],
          ["generation", String(p.generation)],
          ["runout", p.runout_m === null || p.runout_m === undefined ? "–" : `${formatNumber(p.runout_m)} m`],
        ])
      );
      markers.push(marker);
    }
    group.addLayers(markers);
    state.depositLayer = group.addTo(map);
  } catch (error) {
    showMessage(`Deposits: ${describeError(error)}`);
  } finally {
    done();
    renderLayerLegend();
  }
}

// --- rasters ------------------------------------------------------------------------------------
function rasterScenario() {
  if (!state.rasters) return null;
  const volumeClass = scenarioClass();
  return (
    state.rasters.scenarios.find(
      (s) => String(s.volume_class) === volumeClass && s.fragmentation === state.fragmentation && s.fences === state.fences
    ) || null
  );
}

function scenarioLabel(scenario) {
  return `class ${scenario.label} m³, ${configLabel(scenario.fragmentation, scenario.fences).toLowerCase()}`;
}

function renderRasterLegend(shown, message = "") {
  const box = $("raster-legend");
  box.replaceChildren();
  box.dataset.scenarioId = shown ? String(shown.scenario.id) : "";
  box.dataset.kind = shown ? shown.kind : "";
  if (!shown) {
    if (message) box.append(h("p", { class: "hint" }, message));
    return;
  }
  const legend = shown.meta.legend;
  box.append(
    h("p", { class: "legend-title" }, `${legend.label} (${legend.unit})${legend.scale === "log" ? ", log scale" : ""}`),
    h("p", { class: "hint legend-scenario" }, scenarioLabel(shown.scenario))
  );
  if (legend.min === null || legend.min === undefined) {
    box.append(h("p", { class: "hint" }, "No cell reached in this scenario."));
    return;
  }
  box.append(
    h("div", { class: "legend-bar", style: { background: cssGradient(legend.colors) } }),
    h(
      "div",
      { class: "legend-ends" },
      h("span", { dataset: { legendMin: String(legend.min) } }, `${formatNumber(legend.min)} ${legend.unit}`),
      h("span", { dataset: { legendMax: String(legend.max) } }, `${formatNumber(legend.max)} ${legend.unit}`)
    ),
    h("p", { class: "hint" }, "Click the map for the value of a cell.")
  );
}

function removeRaster() {
  if (state.rasterLayer) map.removeLayer(state.rasterLayer);
  state.rasterLayer = null;
  state.raster = null;
}

/**
 * Show the chosen raster. The image on the map and its legend change together, once the new
 * image has loaded: until then the old one stays (no blank map, no legend of another range).
 */
async function refreshRaster() {
  const token = ++state.rasterToken;
  const kind = $("raster-kind").value;
  const scenario = kind ? rasterScenario() : null;
  const url = scenario && scenario.rasters[kind];
  if (!kind || !url) {
    removeRaster();
    renderRasterLegend(null, kind ? "No raster for this volume class and configuration." : "");
    renderLayerLegend();
    return;
  }
  if (state.raster && state.raster.kind === kind && state.raster.scenario.id === scenario.id) return;
  const done = beginLoading("raster");
  try {
    const meta = await getJSON(url);
    if (token !== state.rasterToken) return;
    const next = L.imageOverlay(meta.url, meta.bounds, {
      pane: "rasters",
      opacity: Number($("raster-opacity").value),
      alt: `${meta.legend.label} (${meta.legend.unit})`,
      className: "raster-overlay raster-loading",
      interactive: false,
    });
    await new Promise((resolve, reject) => {
      next.once("load", resolve);
      next.once("error", () => reject(new Error(`the image ${meta.url} did not load`)));
      next.addTo(map);
      const el = next.getElement();
      el.dataset.kind = kind;
      el.dataset.scenarioId = String(scenario.id);
    });
    if (token !== state.rasterToken) {
      map.removeLayer(next);
      return;
    }
    // the swap: one synchronous step, so no frame shows the new image with the old legend
    if (state.rasterLayer) map.removeLayer(state.rasterLayer);
    next.getElement().classList.remove("raster-loading");
    state.rasterLayer = next;
    state.raster = { meta, scenario, kind };
    renderRasterLegend(state.raster);
  } catch (error) {
    if (token === state.rasterToken) {
      removeRaster();
      renderRasterLegend(null, describeError(error));
    }
  } finally {
    done();
    renderLayerLegend();
  }
}

async function loadRasterIndex() {
  try {
    state.rasters = await tracked("raster index", getJSON(config.maps.rasters));
  } catch (error) {
    state.rasters = { kinds: {}, scenarios: [] };
  }
  const kindSelect = $("raster-kind");
  const previousKind = kindSelect.value;
  for (const option of [...kindSelect.options]) if (option.value !== "") option.remove();
  const available = new Set(state.rasters.scenarios.flatMap((s) => Object.keys(s.rasters)));
  for (const [kind, info] of Object.entries(state.rasters.kinds)) {
    if (!available.has(kind)) continue;
    kindSelect.append(h("option", { value: kind }, `${info.label} (${info.unit})`));
  }
  const classSelect = $("scenario-class");
  const previous = classSelect.value;
  classSelect.replaceChildren();
  const seen = new Set();
  for (const scenario of state.rasters.scenarios) {
    if (seen.has(scenario.volume_class)) continue;
    seen.add(scenario.volume_class);
    classSelect.append(h("option", { value: String(scenario.volume_class) }, scenario.label));
  }
  if (previous && seen.has(Number(previous))) classSelect.value = previous;
  classSelect.disabled = seen.size === 0;
  $("layer-deposits").disabled = seen.size === 0;
  if (!available.size) kindSelect.append(h("option", { disabled: true, value: "none" }, "No rasters yet"));
  kindSelect.value = available.has(previousKind) ? previousKind : "";
}

// --- value on click: the stored value of the raster shown, and the elevation ------------------------
function formatCoordinate(value) {
  return Number.isFinite(value) ? value.toLocaleString("en-US", { minimumFractionDigits: 1, maximumFractionDigits: 1 }).replace(/,/g, "\u2009") : "–";
}

async function showValueAt(latlng) {
  const params = { lat: latlng.lat.toFixed(8), lon: latlng.lng.toFixed(8) };
  const shown = state.raster;
  const popup = L.popup({ className: "value-popup", maxWidth: 360, minWidth: 220 }).setLatLng(latlng).setContent(h("p", { class: "hint" }, "Reading the rasters…")).openOn(map);
  const done = beginLoading("cell value");
  try {
    const [elevation, value] = await Promise.all([
      getJSON(config.maps.elevation, params),
      shown && shown.scenario.values && shown.scenario.values[shown.kind]
        ? getJSON(shown.scenario.values[shown.kind], params)
        : Promise.resolve(null),
    ]);
    const rows = [
      ["Elevation", elevation.value === null ? "outside the DEM" : `${formatNumber(elevation.value, 5)} m`, { dataset: { value: String(elevation.value ?? "") } }],
    ];
    const props = { class: "info cell-value", dataset: { lat: String(latlng.lat), lon: String(latlng.lng), x: String(elevation.x), y: String(elevation.y) } };
    if (value) {
      const text =
        value.value === null ? "no data" : value.value === 0 ? `0 ${value.unit} (not reached)` : `${formatNumber(value.value, 4)} ${value.unit}`;
      rows.push([value.label, text, { dataset: { kind: value.kind, value: String(value.value ?? ""), scenarioId: String(shown.scenario.id) } }]);
      rows.push(["Scenario", scenarioLabel(shown.scenario)]);
    } else {
      rows.push(["Raster", "none shown (choose one under Scenario layers)"]);
    }
    const title = `E ${formatCoordinate(elevation.x)}, N ${formatCoordinate(elevation.y)} m`;
    const node = infoNode(title, rows, props);
    node.append(h("p", { class: "hint" }, `${config.crs.name} (EPSG:${config.crs.srid})`));
    if (popup.isOpen()) popup.setContent(node);
  } catch (error) {
    if (popup.isOpen()) popup.setContent(h("p", { class: "hint" }, describeError(error)));
  } finally {
    done();
  }
}

// --- cursor coordinates in the site CRS ----------------------------------------------------------
function siteProjection() {
  const crs = config.crs || {};
  if (!crs.proj4 || typeof proj4 !== "function") return null;
  try {
    return proj4(crs.proj4); // from WGS84 (lon, lat) to the site CRS
  } catch {
    return null;
  }
}

function addCoordinateControl() {
  const projection = siteProjection();
  const Control = L.Control.extend({
    options: { position: "bottomleft" },
    onAdd() {
      const box = h("div", { class: "leaflet-control coords", id: "cursor-coords", "aria-live": "off" });
      box.append(h("span", { class: "coords-value" }, "–"), h("span", { class: "coords-crs" }, projection ? `${config.crs.name} (EPSG:${config.crs.srid})` : "WGS84 (EPSG:4326)"));
      L.DomEvent.disableClickPropagation(box);
      return box;
    },
  });
  const control = new Control().addTo(map);
  const box = control.getContainer();
  const value = box.querySelector(".coords-value");
  map.on("mousemove", (event) => {
    const { lat, lng } = event.latlng;
    if (projection) {
      const [x, y] = projection.forward([lng, lat]);
      box.dataset.x = String(x);
      box.dataset.y = String(y);
      value.textContent = `E ${formatCoordinate(x)}  N ${formatCoordinate(y)} m`;
    } else {
      box.dataset.x = String(lng);
      box.dataset.y = String(lat);
      value.textContent = `${lat.toFixed(6)}°, ${lng.toFixed(6)}°`;
    }
  });
  map.on("mouseout", () => {
    value.textContent = "–";
  });
}

// --- trajectories (only when the API offers a sample): one class and configuration at a time -------
function trajectoriesDescription() {
  const option = $("scenario-class").selectedOptions[0];
  const label = option ? option.textContent : "";
  return `class ${label} m³, ${configLabel(state.fragmentation, state.fences).toLowerCase()}`;
}

async function refreshTrajectories() {
  const token = ++state.trajectoriesToken;
  const checkbox = $("layer-trajectories");
  const note = $("trajectories-note");
  if (!state.trajectoriesUrl) return;
  trajectoriesLayer.clearLayers();
  if (!checkbox.checked) {
    map.removeLayer(trajectoriesLayer);
    note.hidden = true;
    renderLayerLegend();
    return;
  }
  const volumeClass = scenarioClass();
  const key = `${configKey(state.fragmentation, state.fences)}&volume_class=${volumeClass}`;
  if (!state.trajectories.has(key)) {
    const params = { fragmentation: state.fragmentation ? 1 : 0, fences: state.fences ? 1 : 0 };
    if (volumeClass) params.volume_class = volumeClass;
    const promise = getJSON(state.trajectoriesUrl, params);
    promise.catch(() => state.trajectories.delete(key));
    state.trajectories.set(key, promise);
  }
  const description = trajectoriesDescription();
  note.hidden = false;
  note.textContent = `Loading: ${description}`;
  const done = beginLoading("trajectories");
  try {
    const collection = await state.trajectories.get(key);
    if (token !== state.trajectoriesToken) return;
    const count = (collection.features || []).length;
    // not interactive: a click through a line still reads the cell below
    L.geoJSON(collection, { style: TRAJECTORY_STYLE, interactive: false }).eachLayer((l) => trajectoriesLayer.addLayer(l));
    trajectoriesLayer.addTo(map);
    note.dataset.key = key;
    note.dataset.count = String(count);
    note.textContent = count
      ? `Showing ${count} trajectories: ${description}.`
      : `No trajectories stored for ${description}.`;
  } catch (error) {
    if (token === state.trajectoriesToken) note.textContent = `Trajectories: ${describeError(error)}`;
  } finally {
    done();
    renderLayerLegend();
  }
}

function loadTrajectories(site) {
  const url = site && (site.trajectories_url || (site.links && site.links.trajectories));
  if (!url) return;
  state.trajectoriesUrl = url;
  $("layer-trajectories-label").hidden = false;
  $("layer-trajectories").addEventListener("change", refreshTrajectories);
}

// --- the legend of every layer's symbols ----------------------------------------------------------
function lineSymbol(style) {
  return svg(
    "svg",
    { class: "symbol", width: 30, height: 14, viewBox: "0 0 30 14", "aria-hidden": "true" },
    svg("line", {
      x1: 2, y1: 7, x2: 28, y2: 7,
      stroke: style.color,
      "stroke-width": Math.min(style.weight, 6),
      "stroke-opacity": style.opacity ?? 1,
      "stroke-dasharray": style.dashArray || null,
      "stroke-linecap": "round",
    })
  );
}

function areaSymbol(style) {
  return svg(
    "svg",
    { class: "symbol", width: 30, height: 14, viewBox: "0 0 30 14", "aria-hidden": "true" },
    svg("rect", { x: 2, y: 1.5, width: 26, height: 11, fill: style.fillColor, "fill-opacity": style.fillOpacity, stroke: style.color, "stroke-width": style.weight })
  );
}

function circleSymbol(fill, radius, text) {
  return svg(
    "svg",
    { class: "symbol", width: 30, height: 18, viewBox: "0 0 30 18", "aria-hidden": "true" },
    svg("circle", { cx: 15, cy: 9, r: radius, fill, stroke: "#ffffff", "stroke-width": 1 }),
    text ? svg("text", { x: 15, y: 12.5, "text-anchor": "middle", "font-size": 9, fill: "#ffffff" }, text) : null
  );
}

function legendItem(layer, symbol, text, dataset = {}) {
  return h("li", { dataset: { layer, ...dataset } }, symbol, h("span", {}, text));
}

/** One entry per layer on the map, with the symbol the map draws. */
function renderLayerLegend() {
  const list = $("layer-legend");
  if (!list) return;
  const items = [];
  if ($("layer-sections").checked) {
    items.push(legendItem("sections", lineSymbol({ color: NO_RISK_COLOR, weight: 6 }), "Trail section, coloured by the scale above; select one for its QRA"));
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
  if (hillshadeLayer && $("layer-hillshade").checked) {
    const legend = state.hillshadeLegend || {};
    items.push(
      legendItem(
        "hillshade",
        h("span", { class: "symbol symbol-ramp", "aria-hidden": "true", style: { background: "linear-gradient(to right, #000000, #ffffff)" } }),
        `Hillshade of the DEM (elevation ${formatNumber(legend.min, 4)}–${formatNumber(legend.max, 4)} m)`
      )
    );
  }
  if (tileLayer && $("layer-tiles").checked) {
    items.push(legendItem("tiles", h("span", { class: "symbol symbol-tiles", "aria-hidden": "true" }), "Base map tiles"));
  }
  list.replaceChildren(...items);
}

// --- analysis progress ----------------------------------------------------------------------------------
function progressFraction(progress) {
  if (progress === null || progress === undefined) return null;
  if (typeof progress === "number") return progress > 1 ? progress / 100 : progress;
  if (typeof progress.fraction === "number") return progress.fraction;
  if (progress.chunks_total) return progress.chunks_done / progress.chunks_total;
  return null;
}

let pollTimer = null;

function formatDuration(seconds) {
  if (seconds === null || seconds === undefined || !Number.isFinite(seconds)) return "";
  if (seconds < 90) return `${Math.round(seconds)} s`;
  if (seconds < 90 * 60) return `${Math.round(seconds / 60)} min`;
  if (seconds < 48 * 3600) return `${(seconds / 3600).toFixed(1)} h`;
  return `${(seconds / 86400).toFixed(1)} days`;
}

function showAnalysis(analysis) {
  const status = $("analysis-status");
  const bar = $("analysis-progress");
  const button = $("start-analysis");
  const cancel = $("cancel-analysis");
  const container = $("analysis");
  if (!analysis) {
    status.textContent = "Not analysed yet";
    container.dataset.status = "none";
    bar.hidden = true;
    if (button) button.disabled = false;
    if (cancel) cancel.hidden = true;
    return;
  }
  container.dataset.status = analysis.status;
  container.dataset.analysisId = String(analysis.id);
  const running = analysis.status === "queued" || analysis.status === "running";
  const fraction = progressFraction(analysis.progress);
  bar.hidden = !running;
  if (running) {
    const percent = fraction === null ? 0 : Math.round(fraction * 100);
    bar.value = percent;
    const parts = [`Analysis ${analysis.status}: ${percent} %`];
    const eta = analysis.progress && analysis.progress.eta_s;
    if (eta) parts.push(`about ${formatDuration(eta)} left at most`);
    const queue = analysis.queue;
    if (queue && queue.behind) parts.push(`queued behind ${queue.behind} chunks of other analyses`);
    status.textContent = parts.join("; ");
  } else if (analysis.status === "done") {
    const when = analysis.finished ? new Date(analysis.finished).toLocaleString() : "";
    status.textContent = `Analysed ${when}`;
  } else {
    status.textContent = `Last analysis ${analysis.status}${analysis.error ? `: ${analysis.error}` : ""}`;
  }
  if (button) button.disabled = running;
  if (cancel) cancel.hidden = !running;
}

function pollAnalysis(id) {
  clearTimeout(pollTimer);
  const url = config.api.analysis.replace("{id}", id);
  const tick = async () => {
    try {
      const analysis = await getJSON(url);
      showAnalysis(analysis);
      if (analysis.status === "queued" || analysis.status === "running") {
        pollTimer = setTimeout(tick, 1500);
      } else if (analysis.status === "done") {
        state.qra.clear();
        state.deposits.clear();
        state.sectionQra.clear();
        state.trajectories.clear();
        state.raster = null;
        await loadRasterIndex();
        await loadExports();
        await recolour();
        await refreshRaster();
        await refreshDeposits();
        await refreshTrajectories();
      }
    } catch (error) {
      $("analysis-status").textContent = `Progress unavailable: ${describeError(error)}`;
      pollTimer = setTimeout(tick, 5000);
    }
  };
  tick();
}

function analysisOptions() {
  return { force_full: Boolean($("force-full") && $("force-full").checked) };
}

// Start: the estimate first (a short pilot on the server), shown before anything starts; a
// confirmation above the ceiling, nothing at all above the hard limit.
async function startAnalysis() {
  const button = $("start-analysis");
  const confirmButton = $("confirm-analysis");
  const estimate = $("analysis-estimate");
  button.disabled = true;
  confirmButton.hidden = true;
  $("analysis-status").textContent = "Estimating the cost…";
  try {
    const cost = await postJSON(config.api.estimate, analysisOptions());
    estimate.textContent = cost.message || "";
    if (cost.refused || cost.needs_confirmation) {
      $("analysis").dataset.status = cost.refused ? "refused" : "needs-confirmation";
      $("analysis-status").textContent = cost.refused ? "Not started: too large" : "Needs your confirmation";
      confirmButton.hidden = Boolean(cost.refused);
      button.disabled = false;
      return;
    }
    await launchAnalysis();
  } catch (error) {
    $("analysis-status").textContent = `Could not start: ${describeError(error)}`;
    button.disabled = false;
  }
}

async function launchAnalysis() {
  const button = $("start-analysis");
  $("confirm-analysis").hidden = true;
  button.disabled = true;
  $("analysis-status").textContent = "Starting…";
  try {
    const body = await postJSON(config.api.analyse, { ...analysisOptions(), confirm: true });
    $("analysis-estimate").textContent =
      body.estimate && body.estimate.message ? `Started: ${body.estimate.message}` : "";
    showAnalysis({ id: body.analysis_id, status: body.status || "running", progress: 0 });
    pollAnalysis(body.analysis_id); // done at once when every scenario was re-used: reloads the layers
  } catch (error) {
    $("analysis-status").textContent = `Could not start: ${describeError(error)}`;
    button.disabled = false;
  }
}

async function cancelAnalysis() {
  const id = $("analysis").dataset.analysisId;
  if (!id) return;
  const cancel = $("cancel-analysis");
  cancel.disabled = true;
  try {
    const analysis = await postJSON(config.api.cancel.replace("{id}", id));
    clearTimeout(pollTimer);
    showAnalysis(analysis);
    $("analysis-estimate").textContent = "Cancelled: the map keeps showing the previous results.";
  } catch (error) {
    $("analysis-status").textContent = `Could not cancel: ${describeError(error)}`;
  } finally {
    cancel.disabled = false;
  }
}

// --- controls ------------------------------------------------------------------------------------------
function toggleLayer(checkbox, layer) {
  const apply = () => {
    const target = typeof layer === "function" ? layer() : layer;
    if (!target) return;
    if (checkbox.checked) target.addTo(map);
    else map.removeLayer(target);
  };
  checkbox.addEventListener("change", () => {
    apply();
    renderLayerLegend();
  });
  apply();
}

function onConfigChange() {
  state.fences = $("switch-fences").checked;
  state.fragmentation = $("switch-fragmentation").checked;
  fencesLayer.setStyle(fenceStyle());
  renderRasterDownload();
  recolour();
  refreshRaster();
  refreshDeposits();
  refreshTrajectories();
  if (state.panel === "site") updatePanel();
}

function bindControls() {
  $("switch-fences").addEventListener("change", onConfigChange);
  $("switch-fragmentation").addEventListener("change", onConfigChange);
  for (const radio of document.querySelectorAll("input[name=colour-mode]")) {
    radio.addEventListener("change", () => {
      state.mode = document.querySelector("input[name=colour-mode]:checked").value;
      recolour();
    });
  }
  toggleLayer($("layer-sections"), sectionsLayer);
  toggleLayer($("layer-sources"), sourcesLayer);
  toggleLayer($("layer-fences"), fencesLayer);
  toggleLayer($("layer-hillshade"), () => hillshadeLayer);
  $("layer-tiles").addEventListener("change", (event) => {
    setTiles(event.target.checked);
    renderLayerLegend();
  });
  $("layer-deposits").addEventListener("change", refreshDeposits);
  $("raster-kind").addEventListener("change", refreshRaster);
  $("raster-kind").addEventListener("change", renderRasterDownload);
  $("scenario-class").addEventListener("change", () => {
    renderRasterDownload();
    refreshRaster();
    refreshDeposits();
    refreshTrajectories();
    if (state.panel === "site") updatePanel();
  });
  map.on("click", (event) => {
    // a click on a feature (section, fence, source) is for that feature, not for the cell below
    const target = event.originalEvent && event.originalEvent.target;
    if (target instanceof Element && target.closest(".leaflet-interactive, .leaflet-marker-icon")) return;
    showValueAt(event.latlng);
  });
  addCoordinateControl();
  $("raster-opacity").addEventListener("input", (event) => {
    if (state.rasterLayer) state.rasterLayer.setOpacity(Number(event.target.value));
  });
  $("panel-close").addEventListener("click", closePanel);
  document.addEventListener("keydown", (event) => {
    if (event.key === "Escape" && !$("panel").hidden) closePanel();
  });
  $("show-deposit-charts").addEventListener("click", () => {
    state.panel = "site";
    state.selected = null;
    updatePanel();
  });
  $("start-analysis")?.addEventListener("click", startAnalysis);
  $("confirm-analysis")?.addEventListener("click", launchAnalysis);
  $("cancel-analysis")?.addEventListener("click", cancelAnalysis);
  const toggle = $("toggle-controls");
  const narrow = window.matchMedia("(max-width: 820px)");
  const setControls = (open) => {
    document.body.classList.toggle("controls-closed", !open);
    toggle.setAttribute("aria-expanded", String(open));
    map.invalidateSize();
  };
  toggle.addEventListener("click", () => setControls(document.body.classList.contains("controls-closed")));
  setControls(!narrow.matches);
  window.addEventListener("resize", () => map.invalidateSize());
}

// --- downloads: the files of the latest done analysis (GET /api/sites/<id>/exports/) -------------------
function downloadLink(url, text, dataset = {}) {
  return h("a", { href: url, download: "", class: "download", dataset }, text);
}

async function loadExports() {
  const box = $("downloads");
  if (!box || !config.api.exports) return;
  try {
    const index = await getJSON(config.api.exports);
    state.exports = index;
    const items = index.files.map((file) =>
      h("li", {}, downloadLink(file.url, file.label, { export: `${file.name}.${file.format}` }))
    );
    if (index.report && index.report.html) {
      items.push(
        h("li", {}, h("a", { href: index.report.html, class: "download", dataset: { export: "report.html" } }, "Report of the analysis (print-friendly page)")),
        h("li", {}, downloadLink(index.report.pdf, "Report of the analysis (PDF)", { export: "report.pdf" }))
      );
    }
    $("downloads-list").replaceChildren(...items);
    $("downloads-note").textContent = index.analysis_id
      ? `Files of analysis ${index.analysis_id}; rasters: choose a class and a raster above.`
      : "Nothing to download before the first analysis.";
    renderRasterDownload();
  } catch (error) {
    $("downloads-note").textContent = `Downloads unavailable: ${describeError(error)}`;
  }
}

/** The GeoTIFF of the raster shown (class, configuration and kind of the map). */
function renderRasterDownload() {
  const holder = $("raster-download");
  if (!holder) return;
  const rasters = (state.exports && state.exports.rasters) || [];
  const kind = $("raster-kind").value;
  const entry = rasters.find(
    (r) =>
      String(r.volume_class) === scenarioClass() &&
      r.kind === kind &&
      r.fragmentation === state.fragmentation &&
      r.fences === state.fences
  );
  holder.replaceChildren(
    entry ? downloadLink(entry.url, `GeoTIFF of this raster (${entry.unit || "-"})`, { export: "raster.tif", scenarioId: entry.scenario_id, kind }) : ""
  );
}

function renderSectionDownloads(id) {
  const holder = $("section-downloads");
  if (!holder) return;
  holder.replaceChildren(
    downloadLink(config.api.section_qra_table.replace("{id}", id), "QRA table of this section (CSV)", { export: "section-qra-table.csv" }),
    " · ",
    downloadLink(config.api.section_fn_curves.replace("{id}", id), "its F-N curves (CSV)", { export: "section-fn-curves.csv" })
  );
}

// --- start --------------------------------------------------------------------------------------------
async function main() {
  bindControls();
  renderLegend();
  let site = null;
  try {
    site = await tracked("site", getJSON(config.api.site));
  } catch (error) {
    showMessage(`Could not load the site: ${describeError(error)}`);
  }
  const [sections, fences, sources] = await tracked(
    "layers",
    Promise.all(
      [config.api.sections, config.api.fences, config.api.sources].map((url) =>
        getJSON(url).catch((error) => {
          showMessage(describeError(error));
          return { type: "FeatureCollection", features: [] };
        })
      )
    )
  );
  await tracked("hillshade", loadBase(site));
  addSources(sources);
  addFences(fences);
  addSections(sections);
  if (!state.hasFences) {
    $("config-note").textContent = "This site has no fences: both fence settings give the same result.";
  }
  if (!hillshadeLayer && sectionsLayer.getLayers().length) fitTo(sectionsLayer.getBounds());
  await loadRasterIndex();
  await loadExports();
  loadTrajectories(site);
  renderLayerLegend();
  const analysis = site && site.last_analysis;
  showAnalysis(analysis);
  if (site && site.stale && analysis) {
    $("config-note").textContent +=
      " The site's inputs changed after the last analysis: the results shown may be out of date.";
  }
  if (analysis && (analysis.status === "queued" || analysis.status === "running")) pollAnalysis(analysis.id);
  if (analysis) {
    // Also while a re-analysis runs: the stored results of the previous one are shown.
    await recolour();
  } else {
    showMessage("This site has not been analysed yet.");
  }
  document.body.dataset.ready = "true";
}

main();
