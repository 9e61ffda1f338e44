// Requests to the app's own API (same origin, session cookie). Nothing else is ever fetched.

export class ApiError extends Error {
  constructor(status, url, detail) {
    super(`${url}: HTTP ${status}${detail ? ` (${detail})` : ""}`);
    this.status = status;
    this.url = url;
    this.detail = detail;
  }
}

async function detailOf(response) {
  try {
    const body = await response.json();
    return body.detail || JSON.stringify(body);
  } catch {
    return "";
  }
}

export async function getJSON(url, params) {
  const full = params ? `${url}?${new URLSearchParams(params)}` : url;
  const response = await fetch(full, { credentials: "same-origin", headers: { Accept: "application/json" } });
  if (!response.ok) throw new ApiError(response.status, full, await detailOf(response));
  return response.json();
}

/** The CSRF token of the page's forms (the log-out form always has one). */
export function csrfToken() {
  const input = document.querySelector("input[name=csrfmiddlewaretoken]");
  return input ? input.value : "";
}

export async function postJSON(url, body = {}) {
  const response = await fetch(url, {
    method: "POST",
    credentials: "same-origin",
    headers: { Accept: "application/json", "Content-Type": "application/json", "X-CSRFToken": csrfToken() },
    body: JSON.stringify(body),
  });
  if (!response.ok) throw new ApiError(response.status, url, await detailOf(response));
  return response.json();
}

export function pageConfig() {
  return JSON.parse(document.getElementById("page-config").textContent);
}
