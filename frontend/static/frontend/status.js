// The map page's messages and its loading indicator: one counter of what is in flight.
import { ApiError } from "./api.js";

const $ = (id) => document.getElementById(id);

export function showMessage(text) {
  const box = $("map-message");
  box.textContent = text || "";
  box.hidden = !text;
}

export function describeError(error) {
  if (error instanceof ApiError) {
    if (error.status === 404) return "No stored results for this configuration yet.";
    return `The server answered ${error.status}${error.detail ? `: ${error.detail}` : ""}.`;
  }
  return String(error && error.message ? error.message : error);
}

// --- loading indicator: one counter of what is in flight, shown over the map ------------------
const pending = new Map(); // label -> count

/** Show "Loading <label>…" until the returned function is called (once). */
export function beginLoading(label) {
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
export function tracked(label, promise) {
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
