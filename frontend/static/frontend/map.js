// The risk map of one site: Leaflet (global `L`, served from static/vendor/), the REST API
// and the map images of /maps/. Nothing is requested from any other host unless the
// optional production tile URL (settings.ROCKRISK_TILE_URL) is configured.
import {
  cancelAnalysis,
  launchAnalysis,
  needsSimulation,
  pollAnalysis,
  setShownResults,
  showAnalysis,
  startAnalysis,
} from "./analysis.js";
import { getJSON } from "./api.js";
import {
  $,
  comparedConfigs,
  config,
  configKey,
  layers,
  loadQra,
  map,
  sectionsById,
  state,
} from "./context.js";
import { addCoordinateControl } from "./coordinates.js";
import { refreshDeposits } from "./deposits.js";
import { h, infoNode } from "./dom.js";
import { loadExports, renderRasterDownload } from "./downloads.js";
import { renderLayerLegend, renderLegend } from "./legends.js";
import { loadRasterIndex, refreshRaster, showValueAt } from "./rasters.js";
import {
  formatNumber,
  formatRatio,
  formatRisk,
  NO_RISK_COLOR,
  ratioColor,
  riskColor,
  riskRatio,
  zoneColor,
} from "./scale.js";
import { closePanel, updatePanel } from "./section-panel.js";
import { beginLoading, describeError, showMessage, tracked } from "./status.js";
import { FENCE_STYLES, SECTION_CASING, SECTION_END, SECTION_LINE, SOURCE_STYLE } from "./symbols.js";
import { loadTrajectories, refreshTrajectories } from "./trajectories.js";

function fitTo(bounds) {
  if (bounds) map.fitBounds(bounds, { padding: [12, 12] });
}

async function loadBase(site) {
  let bounds = site && site.bounds_wgs84;
  try {
    const hillshade = await getJSON(config.maps.hillshade);
    layers.hillshade = L.imageOverlay(hillshade.url, hillshade.bounds, {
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
    layers.tiles = L.tileLayer(config.tile_url, { maxZoom: 21, maxNativeZoom: 19, attribution: "Base map" });
    setTiles(true);
  }
  fitTo(bounds);
}

function setTiles(on) {
  if (!layers.tiles) return;
  if (on) layers.tiles.addTo(map);
  else map.removeLayer(layers.tiles);
  if (layers.hillshade) layers.hillshade.setOpacity(on ? 0.55 : 1);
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
  }).eachLayer((layer) => layers.sources.addLayer(layer));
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
  }).eachLayer((layer) => layers.fences.addLayer(layer));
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

/** From this zoom on, every section carries its name on the map (below it, the tooltip on
 * hover and the list): at 16, 100 m of trail are about 75 px, room for a short name. */
export const LABEL_MIN_ZOOM = 16;

/** The names and borders of the sections: a casing under every line, white ticks at their
 * ends, labels at their middles (text nodes: names come from users). */
function addSectionDecorations(collection) {
  L.geoJSON(collection, { pane: "section-casing", interactive: false, style: SECTION_CASING }).eachLayer((layer) =>
    layers.sectionCasing.addLayer(layer)
  );
  for (const layer of layers.sections.getLayers()) {
    const id = layer.feature ? featureId(layer.feature) : "";
    const lines = L.LineUtil.isFlat(layer.getLatLngs()) ? [layer.getLatLngs()] : layer.getLatLngs();
    for (const line of lines) {
      for (const end of [line[0], line[line.length - 1]]) {
        layers.sectionEnds.addLayer(L.circleMarker(end, { ...SECTION_END, pane: "section-ends", interactive: false }));
      }
    }
    const label = L.marker(layer.getCenter(), {
      pane: "section-labels",
      interactive: false,
      keyboard: false,
      icon: L.divIcon({ className: "section-label", iconSize: null, html: h("span", { class: "section-label-text", dataset: { sectionId: id } }, state.sectionNames.get(id) || "") }),
    });
    layers.sectionLabels.addLayer(label);
  }
}

function updateSectionLabels() {
  const show = $("layer-sections").checked && map.getZoom() >= LABEL_MIN_ZOOM;
  if (show) layers.sectionLabels.addTo(map);
  else map.removeLayer(layers.sectionLabels);
  document.body.dataset.sectionLabels = String(show);
}

function addSections(collection) {
  const list = $("section-list");
  list.replaceChildren();
  L.geoJSON(collection, {
    pane: "sections",
    style: SECTION_LINE,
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
  }).eachLayer((layer) => layers.sections.addLayer(layer));
  addSectionDecorations(collection);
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
    setShownResults(current, state.staleReasons);
    const read = current.acceptability;
    state.lines = read ? [formatRisk(read.lower_line, 0), formatRisk(read.upper_line, 0)] : null;
    const byId = sectionsById(current);
    const numerators = compared && sectionsById(compared[0]);
    const denominators = compared && sectionsById(compared[1]);
    for (const id of state.sectionLayers.keys()) {
      const section = byId.get(id);
      const risk = section ? section.total_risk : null;
      if (state.mode === "risk") {
        const text = section && section.bounded ? `< ${formatRisk(section.upper_bound, 1)} /yr (not reached)` : `${formatRisk(risk)} /yr`;
        setSectionAppearance(id, { color: riskColor(risk), risk, text });
      } else if (state.mode === "lines") {
        const read = section ? section.acceptability : null;
        const zone = read ? read.zone : "unknown";
        setSectionAppearance(id, { color: zoneColor(zone), risk, text: read ? read.text : "no result" });
        const el = state.sectionLayers.get(id).getElement();
        if (el) el.dataset.zone = zone;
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
        : current.bounded
          ? ` (not reached: < ${formatRisk(current.upper_bound, 1)} /yr, 95 %)`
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

// --- panel ---------------------------------------------------------------------------------------

// --- deposits -----------------------------------------------------------------------------------

// --- rasters ------------------------------------------------------------------------------------

// --- value on click: the stored value of the raster shown, and the elevation ------------------------

// --- cursor coordinates in the site CRS ----------------------------------------------------------

// --- trajectories (only when the API offers a sample): one class and configuration at a time -------

// --- after an analysis: every layer from the new results -----------------------------------------------
async function reloadResults() {
  state.staleReasons = []; // requesting the analysis cleared them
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
  layers.fences.setStyle(fenceStyle());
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
  toggleLayer($("layer-sections"), layers.sections);
  toggleLayer($("layer-sections"), layers.sectionCasing);
  toggleLayer($("layer-sections"), layers.sectionEnds);
  $("layer-sections").addEventListener("change", updateSectionLabels);
  map.on("zoomend", updateSectionLabels);
  toggleLayer($("layer-sources"), layers.sources);
  toggleLayer($("layer-fences"), layers.fences);
  toggleLayer($("layer-hillshade"), () => layers.hillshade);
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
  $("start-analysis")?.addEventListener("click", () => startAnalysis(config.api, reloadResults));
  $("confirm-analysis")?.addEventListener("click", () => launchAnalysis(config.api, reloadResults));
  $("cancel-analysis")?.addEventListener("click", () => cancelAnalysis(config.api));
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
  updateSectionLabels();
  if (!state.hasFences) {
    $("config-note").textContent = "This site has no fences: both fence settings give the same result.";
  }
  if (!layers.hillshade && layers.sections.getLayers().length) fitTo(layers.sections.getBounds());
  await loadRasterIndex();
  await loadExports();
  loadTrajectories(site);
  renderLayerLegend();
  const analysis = site && site.last_analysis;
  showAnalysis(analysis);
  state.staleReasons = (site && site.stale && site.stale_reasons) || [];
  // only a change that needs a simulation leaves the map behind: the QRA inputs are read live
  if (site && site.stale && analysis && needsSimulation(state.staleReasons)) {
    $("config-note").textContent +=
      " The site's inputs changed after the last analysis: the results shown may be out of date.";
  }
  if (analysis && (analysis.status === "queued" || analysis.status === "running")) pollAnalysis(config.api, analysis.id, reloadResults);
  if (analysis) {
    // Also while a re-analysis runs: the stored results of the previous one are shown.
    await recolour();
  } else {
    showMessage("This site has not been analysed yet.");
  }
  document.body.dataset.ready = "true";
}

main();
