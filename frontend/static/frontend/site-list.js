// The site list: one row per site with its latest analysis (GET /api/sites/).
import { getJSON, pageConfig } from "./api.js";

const config = pageConfig();
const status = document.getElementById("sites-status");
const table = document.getElementById("site-table");

function formatTime(iso) {
  if (!iso) return "–";
  const date = new Date(iso);
  return Number.isNaN(date.getTime()) ? iso : date.toLocaleString();
}

function statusText(analysis) {
  if (!analysis) return "never analysed";
  if (analysis.status === "running" && analysis.progress !== undefined && analysis.progress !== null) {
    const fraction = analysis.progress > 1 ? analysis.progress / 100 : analysis.progress;
    return `running (${Math.round(fraction * 100)} %)`;
  }
  return analysis.status;
}

function cell(row, text, className) {
  const td = row.insertCell();
  td.textContent = text;
  if (className) td.className = className;
  return td;
}

async function main() {
  let sites;
  try {
    sites = await getJSON(config.api.sites);
  } catch (error) {
    status.textContent = `Could not load the sites: ${error.message}`;
    return;
  }
  if (Array.isArray(sites.results)) sites = sites.results;
  const body = table.tBodies[0];
  for (const site of sites) {
    const row = body.insertRow();
    row.dataset.siteId = site.id;
    const url = config.site_url.replace("{id}", site.id);
    const nameCell = row.insertCell();
    const link = document.createElement("a");
    link.href = url;
    link.textContent = site.name;
    nameCell.append(link);
    if (site.is_synthetic) {
      const badge = document.createElement("span");
      badge.className = "badge badge-synthetic";
      badge.textContent = "synthetic";
      nameCell.append(" ", badge);
    }
    const analysis = site.last_analysis;
    cell(row, formatTime(analysis && (analysis.finished || analysis.started || analysis.created)), "time");
    const statusCell = cell(row, statusText(analysis));
    statusCell.dataset.status = analysis ? analysis.status : "none";
    statusCell.className = `status status-${analysis ? analysis.status : "none"}`;
    const open = row.insertCell();
    const button = document.createElement("a");
    button.href = url;
    button.className = "button";
    button.textContent = "Open map";
    button.setAttribute("aria-label", `Open the map of ${site.name}`);
    open.append(button);
  }
  status.textContent = sites.length ? `${sites.length} site${sites.length === 1 ? "" : "s"}` : "No sites yet.";
  table.hidden = sites.length === 0;
}

main();
