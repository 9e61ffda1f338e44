// The cursor's coordinates in the site CRS (proj4, from the page config), as a map control.
import { config, map } from "./context.js";
import { h } from "./dom.js";

export function formatCoordinate(value) {
  return Number.isFinite(value) ? value.toLocaleString("en-US", { minimumFractionDigits: 1, maximumFractionDigits: 1 }).replace(/,/g, "\u2009") : "–";
}

export function siteProjection() {
  const crs = config.crs || {};
  if (!crs.proj4 || typeof proj4 !== "function") return null;
  try {
    return proj4(crs.proj4); // from WGS84 (lon, lat) to the site CRS
  } catch {
    return null;
  }
}

export function addCoordinateControl() {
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
