// The risk map of one site: Leaflet (global `L`, served from static/vendor/), the REST API
// and the map images of /maps/. Nothing is requested from any other host unless the
// optional production tile URL (settings.ROCKRISK_TILE_URL) is configured.
import { ApiError, getJSON, pageConfig, postJSON } from "./api.js";
import { renderDeposits, renderSection } from "./panel.js";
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
  hasFences: false,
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

// --- the map ------------------------------------------------------------------------------------
const map = L.map("map", { zoomSnap: 0.25, keyboard: true, maxZoom: 21, minZoom: 8 });
map.attributionControl.setPrefix("Leaflet");
for (const [name, zIndex] of [["base", 250], ["rasters", 350], ["sections", 450]]) {
  map.createPane(name).style.zIndex = String(zIndex);
}
map.getPane("base").style.pointerEvents = "none";
map.getPane("rasters").style.pointerEvents = "none";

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

function popupHtml(title, rows) {
  const escape = (text) => String(text).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]);
  const body = rows.map(([k, v]) => `<tr><th scope="row">${escape(k)}</th><td>${escape(v)}</td></tr>`).join("");
  return `<strong>${escape(title)}</strong><table class="popup-table">${body}</table>`;
}

function addSources(collection) {
  L.geoJSON(collection, {
    style: { color: "#7b3f00", weight: 1.5, fillColor: "#c07a3a", fillOpacity: 0.35 },
    pointToLayer: (feature, latlng) =>
      L.circleMarker(latlng, { radius: 6, color: "#7b3f00", weight: 2, fillColor: "#c07a3a", fillOpacity: 0.8 }),
    onEachFeature: (feature, layer) => {
      const p = feature.properties || {};
      layer.bindPopup(popupHtml(p.name || "Source area", [["weight", formatNumber(p.weight)]]));
      layer.on("add", () => {
        if (!layer.getElement()) return;
        layer.getElement().setAttribute("data-source-id", featureId(feature));
        keyboardPopup(layer, `Source area ${p.name || ""}`);
      });
    },
  }).eachLayer((layer) => sourcesLayer.addLayer(layer));
}

function fenceStyle() {
  return state.fences
    ? { color: "#111111", weight: 4, opacity: 0.95, dashArray: null }
    : { color: "#555555", weight: 3, opacity: 0.6, dashArray: "6 6" };
}

function addFences(collection) {
  state.hasFences = (collection.features || []).length > 0;
  L.geoJSON(collection, {
    style: fenceStyle,
    onEachFeature: (feature, layer) => {
      const p = feature.properties || {};
      layer.bindPopup(
        popupHtml(p.name || "Fence", [
          ["capacity", `${formatNumber(p.capacity_kj)} kJ`],
          ["height", `${formatNumber(p.height_m)} m`],
        ])
      );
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
      layer.bindTooltip(name, { sticky: true });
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
      button.innerHTML = '<span class="swatch" aria-hidden="true"></span><span class="name"></span><span class="value"></span>';
      button.querySelector(".name").textContent = name;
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
    layer.setTooltipContent(`${state.sectionNames.get(id)}: ${text}`);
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
    document.body.dataset.config = configKey(state.fragmentation, state.fences);
    document.body.dataset.mode = state.mode;
    updatePanel();
  } catch (error) {
    if (token !== state.recolourToken) return;
    for (const id of state.sectionLayers.keys()) setSectionAppearance(id, { color: NO_RISK_COLOR, risk: null, text: "no result" });
    showMessage(describeError(error));
  } finally {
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
      const li = document.createElement("li");
      li.innerHTML = '<span class="threshold-mark" aria-hidden="true"></span>';
      li.append(threshold.label);
      notes.append(li);
    }
  }
  const none = document.createElement("li");
  none.innerHTML = `<span class="swatch" style="background:${NO_RISK_COLOR}" aria-hidden="true"></span>`;
  none.append(state.mode === "risk" ? "not reached (risk 0)" : "nothing to compare (0 / 0)");
  notes.append(none);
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

async function updatePanel() {
  if (state.panel === "section" && state.selected !== null) {
    const id = state.selected;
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
    } catch (error) {
      showMessage(describeError(error));
    }
  } else if (state.panel === "site") {
    try {
      const deposits = await loadDeposits(state.fragmentation, state.fences);
      if (state.panel !== "site") return;
      openPanel("site");
      const classLabel = $("scenario-class").selectedOptions[0]?.textContent || "";
      renderDeposits(deposits, { configLabel: `${configLabel(state.fragmentation, state.fences)}; volume class ${classLabel}` });
    } catch (error) {
      showMessage(describeError(error));
    }
  }
}

// --- deposits -----------------------------------------------------------------------------------
async function refreshDeposits() {
  if (state.depositLayer) {
    map.removeLayer(state.depositLayer);
    state.depositLayer = null;
  }
  if (!$("layer-deposits").checked) return;
  try {
    const collection = await loadDeposits(state.fragmentation, state.fences);
    if (!$("layer-deposits").checked) return;
    const volumes = (collection.features || []).map((f) => f.properties.volume_m3).filter((v) => v > 0);
    const lo = Math.cbrt(Math.min(...volumes));
    const hi = Math.cbrt(Math.max(...volumes));
    const group = L.markerClusterGroup({ chunkedLoading: true, showCoverageOnHover: false, maxClusterRadius: 40 });
    const markers = [];
    for (const feature of collection.features || []) {
      const [lon, lat] = feature.geometry.coordinates;
      const p = feature.properties || {};
      const size = Math.round(6 + (hi > lo ? ((Math.cbrt(p.volume_m3) - lo) / (hi - lo)) * 16 : 4));
      const icon = L.divIcon({
        className: "deposit-icon",
        html: `<span style="width:${size}px;height:${size}px"></span>`,
        iconSize: [size, size],
      });
      const marker = L.marker([lat, lon], { icon, keyboard: false, title: `${formatNumber(p.volume_m3)} m³` });
      marker.bindPopup(
        popupHtml("Deposit", [
          ["volume", `${formatNumber(p.volume_m3)} m³`],
          ["generation", p.generation],
          ["runout", p.runout_m === null || p.runout_m === undefined ? "–" : `${formatNumber(p.runout_m)} m`],
        ])
      );
      markers.push(marker);
    }
    group.addLayers(markers);
    state.depositLayer = group.addTo(map);
  } catch (error) {
    showMessage(`Deposits: ${describeError(error)}`);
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

function renderRasterLegend(meta) {
  const box = $("raster-legend");
  box.replaceChildren();
  if (!meta) return;
  const legend = meta.legend;
  const title = document.createElement("p");
  title.className = "legend-title";
  title.textContent = `${legend.label} (${legend.unit})${legend.scale === "log" ? ", log scale" : ""}`;
  box.append(title);
  if (legend.min === null || legend.min === undefined) {
    const empty = document.createElement("p");
    empty.className = "hint";
    empty.textContent = "No cell reached in this scenario.";
    box.append(empty);
    return;
  }
  const bar = document.createElement("div");
  bar.className = "legend-bar";
  bar.style.background = cssGradient(legend.colors);
  const ends = document.createElement("div");
  ends.className = "legend-ends";
  const lo = document.createElement("span");
  lo.dataset.legendMin = String(legend.min);
  lo.textContent = `${formatNumber(legend.min)} ${legend.unit}`;
  const hi = document.createElement("span");
  hi.dataset.legendMax = String(legend.max);
  hi.textContent = `${formatNumber(legend.max)} ${legend.unit}`;
  ends.append(lo, hi);
  box.append(bar, ends);
}

async function refreshRaster() {
  const kind = $("raster-kind").value;
  if (state.rasterLayer) {
    map.removeLayer(state.rasterLayer);
    state.rasterLayer = null;
  }
  if (!kind) {
    renderRasterLegend(null);
    return;
  }
  const scenario = rasterScenario();
  const url = scenario && scenario.rasters[kind];
  if (!url) {
    renderRasterLegend(null);
    $("raster-legend").textContent = "No raster for this volume class and configuration.";
    return;
  }
  try {
    const meta = await getJSON(url);
    if ($("raster-kind").value !== kind || rasterScenario() !== scenario) return;
    state.rasterLayer = L.imageOverlay(meta.url, meta.bounds, {
      pane: "rasters",
      opacity: Number($("raster-opacity").value),
      alt: `${meta.legend.label} (${meta.legend.unit})`,
      className: "raster-overlay",
      interactive: false,
    }).addTo(map);
    const el = state.rasterLayer.getElement();
    if (el) {
      el.dataset.kind = kind;
      el.dataset.scenarioId = String(scenario.id);
    }
    renderRasterLegend(meta);
  } catch (error) {
    $("raster-legend").textContent = describeError(error);
  }
}

async function loadRasterIndex() {
  try {
    state.rasters = await getJSON(config.maps.rasters);
  } catch (error) {
    state.rasters = { kinds: {}, scenarios: [] };
  }
  const kindSelect = $("raster-kind");
  const previousKind = kindSelect.value;
  for (const option of [...kindSelect.options]) if (option.value !== "") option.remove();
  const available = new Set(state.rasters.scenarios.flatMap((s) => Object.keys(s.rasters)));
  for (const [kind, info] of Object.entries(state.rasters.kinds)) {
    if (!available.has(kind)) continue;
    const option = document.createElement("option");
    option.value = kind;
    option.textContent = `${info.label} (${info.unit})`;
    kindSelect.append(option);
  }
  const classSelect = $("scenario-class");
  const previous = classSelect.value;
  classSelect.replaceChildren();
  const seen = new Set();
  for (const scenario of state.rasters.scenarios) {
    if (seen.has(scenario.volume_class)) continue;
    seen.add(scenario.volume_class);
    const option = document.createElement("option");
    option.value = String(scenario.volume_class);
    option.textContent = scenario.label;
    classSelect.append(option);
  }
  if (previous && seen.has(Number(previous))) classSelect.value = previous;
  classSelect.disabled = seen.size === 0;
  $("layer-deposits").disabled = seen.size === 0;
  if (!available.size) {
    const option = document.createElement("option");
    option.disabled = true;
    option.value = "none";
    option.textContent = "No rasters yet";
    kindSelect.append(option);
  }
  kindSelect.value = available.has(previousKind) ? previousKind : "";
}

// --- trajectories (only when the API offers a sample) ------------------------------------------------
async function loadTrajectories(site) {
  const url = site && (site.trajectories_url || (site.links && site.links.trajectories));
  if (!url) return;
  $("layer-trajectories-label").hidden = false;
  $("layer-trajectories").addEventListener("change", async (event) => {
    if (!event.target.checked) {
      map.removeLayer(trajectoriesLayer);
      return;
    }
    if (!trajectoriesLayer.getLayers().length) {
      try {
        const collection = await getJSON(url, { fragmentation: state.fragmentation ? 1 : 0, fences: state.fences ? 1 : 0 });
        L.geoJSON(collection, { style: { color: "#2b5c8a", weight: 1, opacity: 0.5 } }).eachLayer((l) =>
          trajectoriesLayer.addLayer(l)
        );
      } catch (error) {
        showMessage(`Trajectories: ${describeError(error)}`);
      }
    }
    trajectoriesLayer.addTo(map);
  });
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

function showAnalysis(analysis) {
  const status = $("analysis-status");
  const bar = $("analysis-progress");
  const button = $("start-analysis");
  const container = $("analysis");
  if (!analysis) {
    status.textContent = "Not analysed yet";
    container.dataset.status = "none";
    bar.hidden = true;
    if (button) button.disabled = false;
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
    status.textContent = `Analysis ${analysis.status}: ${percent} %`;
  } else if (analysis.status === "done") {
    const when = analysis.finished ? new Date(analysis.finished).toLocaleString() : "";
    status.textContent = `Analysed ${when}`;
  } else {
    status.textContent = `Last analysis ${analysis.status}${analysis.error ? `: ${analysis.error}` : ""}`;
  }
  if (button) button.disabled = running;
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
        await loadRasterIndex();
        await recolour();
        await refreshDeposits();
      }
    } catch (error) {
      $("analysis-status").textContent = `Progress unavailable: ${describeError(error)}`;
      pollTimer = setTimeout(tick, 5000);
    }
  };
  tick();
}

async function startAnalysis() {
  const button = $("start-analysis");
  button.disabled = true;
  try {
    const response = await postJSON(config.api.analyse);
    const id = response.id ?? response.analysis_id ?? (response.analysis && response.analysis.id);
    showAnalysis({ id, status: response.status || "queued", progress: 0 });
    pollAnalysis(id);
  } catch (error) {
    $("analysis-status").textContent = `Could not start: ${describeError(error)}`;
    button.disabled = false;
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
  checkbox.addEventListener("change", apply);
  apply();
}

function onConfigChange() {
  state.fences = $("switch-fences").checked;
  state.fragmentation = $("switch-fragmentation").checked;
  fencesLayer.setStyle(fenceStyle());
  recolour();
  refreshRaster();
  refreshDeposits();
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
  $("layer-tiles").addEventListener("change", (event) => setTiles(event.target.checked));
  $("layer-deposits").addEventListener("change", refreshDeposits);
  $("raster-kind").addEventListener("change", refreshRaster);
  $("scenario-class").addEventListener("change", () => {
    refreshRaster();
    refreshDeposits();
    if (state.panel === "site") updatePanel();
  });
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

// --- start --------------------------------------------------------------------------------------------
async function main() {
  bindControls();
  renderLegend();
  let site = null;
  try {
    site = await getJSON(config.api.site);
  } catch (error) {
    showMessage(`Could not load the site: ${describeError(error)}`);
  }
  const [sections, fences, sources] = await Promise.all(
    [config.api.sections, config.api.fences, config.api.sources].map((url) =>
      getJSON(url).catch((error) => {
        showMessage(describeError(error));
        return { type: "FeatureCollection", features: [] };
      })
    )
  );
  await loadBase(site);
  addSources(sources);
  addFences(fences);
  addSections(sections);
  if (!state.hasFences) {
    $("config-note").textContent = "This site has no fences: both fence settings give the same result.";
  }
  if (!hillshadeLayer && sectionsLayer.getLayers().length) fitTo(sectionsLayer.getBounds());
  await loadRasterIndex();
  loadTrajectories(site);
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
