// Deposits on the map: stopped blocks and fragments of the chosen class, clustered.
import { $, loadDeposits, map, state } from "./context.js";
import { h, infoNode } from "./dom.js";
import { renderLayerLegend } from "./legends.js";
import { formatNumber } from "./scale.js";
import { beginLoading, describeError, showMessage } from "./status.js";

/** Cluster icons in three violet tones by the number of deposits (text as a text node). */
export function depositClusterIcon(cluster) {
  const count = cluster.getChildCount();
  const size = count < 10 ? "small" : count < 100 ? "medium" : "large";
  const px = { small: 30, medium: 36, large: 44 }[size];
  return L.divIcon({
    html: h("span", {}, String(count)),
    className: `marker-cluster deposit-cluster deposit-cluster-${size}`,
    iconSize: L.point(px, px),
  });
}

export async function refreshDeposits() {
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
