// The page's shared context: its config, the Leaflet map with its panes and layers, the state
// of the switches and the cached API responses, and the configuration keys.
import { getJSON, pageConfig } from "./api.js";

export const config = pageConfig();
export const $ = (id) => document.getElementById(id);

export const state = {
  fences: false,
  fragmentation: true,
  mode: "risk", // "risk" | "lines" | "ratio-fragmentation" | "ratio-fences"
  lines: null, // the site's acceptability lines as shown, [lower, upper] (/yr), from the QRA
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
  staleReasons: [], // the site's stale_reasons ({reason, at, scope}) when the page loaded
};

// --- the map and its layers ------------------------------------------------------------
export const map = L.map("map", { zoomSnap: 0.25, keyboard: true, maxZoom: 21, minZoom: 8 });
map.attributionControl.setPrefix("Leaflet");
for (const [name, zIndex] of [
  ["base", 250],
  ["rasters", 350],
  ["section-casing", 440],
  ["sections", 450],
  ["section-ends", 455],
  ["section-labels", 460],
]) {
  map.createPane(name).style.zIndex = String(zIndex);
}
for (const name of ["base", "rasters", "section-casing", "section-ends", "section-labels"]) {
  map.getPane(name).style.pointerEvents = "none";
}
L.control.scale({ imperial: false, maxWidth: 160, position: "bottomleft" }).addTo(map);


/** The map's layers: hillshade and tiles once loaded, the feature groups at once. */
export const layers = {
  hillshade: null,
  tiles: null,
  sources: L.featureGroup(),
  fences: L.featureGroup(),
  sections: L.featureGroup(),
  // drawn with the sections: a dark casing under them, a tick at each end (the borders
  // between neighbours of one colour) and their names from LABEL_MIN_ZOOM on
  sectionCasing: L.featureGroup(),
  sectionEnds: L.featureGroup(),
  sectionLabels: L.featureGroup(),
  trajectories: L.featureGroup(),
};

export function configKey(fragmentation, fences) {
  return `fragmentation=${fragmentation ? 1 : 0}&fences=${fences ? 1 : 0}`;
}

export function configLabel(fragmentation, fences) {
  return `${fragmentation ? "Fragmental" : "Unfragmented"}, ${fences ? "with fences" : "without fences"}`;
}

export function loadQra(fragmentation, fences) {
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
export function scenarioClass() {
  return $("scenario-class").value;
}

// What the trajectory sample shows (its class and configuration): the legend and the layer's
// note both say it, so it lives here, below both.
export function trajectoriesDescription() {
  const option = $("scenario-class").selectedOptions[0];
  const label = option ? option.textContent : ""; // with its unit (rasters.js volumeLabel)
  return `class ${label}, ${configLabel(state.fragmentation, state.fences).toLowerCase()}`;
}

export function loadDeposits(fragmentation, fences, volumeClass = scenarioClass()) {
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
export function comparedConfigs() {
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

export function sectionsById(qra) {
  return new Map((qra.sections || []).map((s) => [String(s.section_id), s]));
}
