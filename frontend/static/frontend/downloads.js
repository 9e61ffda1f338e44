// Downloads: the files of the latest done analysis (GET /api/sites/<id>/exports/).
import { getJSON } from "./api.js";
import { $, config, scenarioClass, state } from "./context.js";
import { h } from "./dom.js";
import { describeError } from "./status.js";

export function downloadLink(url, text, dataset = {}) {
  return h("a", { href: url, download: "", class: "download", dataset }, text);
}

export async function loadExports() {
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
export function renderRasterDownload() {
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

export function renderSectionDownloads(id) {
  const holder = $("section-downloads");
  if (!holder) return;
  holder.replaceChildren(
    downloadLink(config.api.section_qra_table.replace("{id}", id), "QRA table of this section (CSV)", { export: "section-qra-table.csv" }),
    " · ",
    downloadLink(config.api.section_fn_curves.replace("{id}", id), "its F-N curves (CSV)", { export: "section-fn-curves.csv" })
  );
}
