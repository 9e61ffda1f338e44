// Building DOM nodes without HTML strings. Every name on the page comes from users (sections,
// fences, sources, classes, sites): it is only ever put into the page as a text node or an
// attribute value, never parsed as HTML. Leaflet's bindTooltip/bindPopup/divIcon parse a
// string as HTML, so they are given the nodes built here instead.

const SVG = "http://www.w3.org/2000/svg";

function append(parent, children) {
  for (const child of children.flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    parent.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return parent;
}

function setProps(node, props) {
  for (const [key, value] of Object.entries(props || {})) {
    if (value === null || value === undefined || value === false) continue;
    if (key.startsWith("on")) throw new Error(`h(): event handler attribute ${key} refused; use addEventListener`);
    if (key === "class") node.setAttribute("class", value);
    else if (key === "dataset") Object.assign(node.dataset, value);
    else if (key === "style") Object.assign(node.style, value); // CSSOM: allowed by the CSP
    else node.setAttribute(key, value === true ? "" : String(value));
  }
  return node;
}

/** `h("li", {class: "x", dataset: {id: 3}}, "text", child)`: an element; strings become text. */
export function h(tag, props, ...children) {
  return append(setProps(document.createElement(tag), props), children);
}

/** The same for SVG elements (presentation attributes only: the CSP allows no inline style). */
export function svg(tag, props, ...children) {
  return append(setProps(document.createElementNS(SVG, tag), props), children);
}

/** A popup or tooltip body: a bold title and an optional table of [label, value] rows. */
export function infoNode(title, rows = [], props = {}) {
  const node = h("div", { class: "info", ...props }, h("strong", { class: "info-title" }, title));
  if (rows.length) {
    node.append(
      h(
        "table",
        { class: "popup-table" },
        h("tbody", {}, rows.map(([label, value, cellProps]) => h("tr", {}, h("th", { scope: "row" }, label), h("td", cellProps || {}, value))))
      )
    );
  }
  return node;
}

/** HTML-escape a string, for the rare API that insists on an HTML string. */
export function escapeHtml(text) {
  return String(text).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
}
