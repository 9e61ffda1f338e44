// Colour scales of the risk map. Pure functions, shared by the page and the browser tests
// (tests/frontend/test_browser_map.py imports this module to compute the colours it expects).

/** Section risk to all its visitors (total_risk, /yr): log10 scale from 1e-8 to 1e-1, one ramp stop per decade. */
export const RISK_DECADES = [-8, -7, -6, -5, -4, -3, -2, -1];
export const RISK_COLORS = ["#006837", "#1a9850", "#a6d96a", "#fee08b", "#f46d43", "#d73027", "#a50026", "#49000f"];
/** Common acceptability criteria for individual risk (/yr), marked on the legend. */
export const RISK_THRESHOLDS = [
  { value: 1e-4, label: "1e-4 /yr: tolerable limit" },
  { value: 1e-6, label: "1e-6 /yr: broadly acceptable" },
];
/** Sections no event reaches (risk 0), and missing values. */
export const NO_RISK_COLOR = "#8c8c8c";

/**
 * The sides of the acceptability lines (risk.qra.acceptability's zones), safest first: a
 * section's individual-risk 95 % interval against the site's lines. "straddles": the
 * interval contains a line (undecided), a hatched-looking purple that no side uses.
 */
export const ZONE_STYLES = [
  { zone: "negligible", color: "#1a9850", label: "negligible: below a tenth of the lower line" },
  { zone: "below", color: "#a6d96a", label: "broadly acceptable: below the lower line" },
  { zone: "between", color: "#fdae61", label: "tolerable if ALARP: between the lines" },
  { zone: "above", color: "#a50026", label: "intolerable: above the upper line" },
  { zone: "straddles", color: "#7b3294", label: "undecided: the interval contains a line" },
  { zone: "lower bound", color: "#4d4d4d", label: "not read: a class's numbers are a lower bound (fragment budget)" },
];

/** The colour of a zone; grey for "unknown" or a missing one. */
export function zoneColor(zone) {
  const style = ZONE_STYLES.find((s) => s.zone === zone);
  return style ? style.color : NO_RISK_COLOR;
}

/** Ratio of two risks: log10 scale from 0.1 to 10, neutral at 1. A diverging scale whose
 * neutral is a pale yellow, not white (ColorBrewer RdYlBu): a section with an unchanged risk
 * stays visible on the grey hillshade, over the sections' dark casing. */
export const RATIO_DECADES = [-1, -0.5, 0, 0.5, 1];
export const RATIO_COLORS = ["#4575b4", "#91bfdb", "#ffffbf", "#fc8d59", "#d73027"];
/** Past the ramp's ends, with an entry each in the legend: a risk reduced to 0 (ratio 0) and a
 * risk where the other configuration has none (ratio infinite). */
export const RATIO_ZERO_COLOR = "#313695";
export const RATIO_INFINITE_COLOR = "#a50026";

function hexToRgb(hex) {
  const n = parseInt(hex.slice(1), 16);
  return [(n >> 16) & 255, (n >> 8) & 255, n & 255];
}

function rgbToHex(rgb) {
  return "#" + rgb.map((c) => Math.round(c).toString(16).padStart(2, "0")).join("");
}

/** Piecewise-linear interpolation of `colors` at `x` between the `stops` (clamped). */
export function rampColor(x, stops, colors) {
  if (x <= stops[0]) return colors[0];
  const last = stops.length - 1;
  if (x >= stops[last]) return colors[last];
  let i = 0;
  while (x > stops[i + 1]) i += 1;
  const t = (x - stops[i]) / (stops[i + 1] - stops[i]);
  const a = hexToRgb(colors[i]);
  const b = hexToRgb(colors[i + 1]);
  return rgbToHex(a.map((c, k) => c + t * (b[k] - c)));
}

/** The colour of an annual risk (/yr); grey for 0, null or non-finite values. */
export function riskColor(risk) {
  if (risk === null || risk === undefined || !Number.isFinite(risk) || risk <= 0) return NO_RISK_COLOR;
  return rampColor(Math.log10(risk), RISK_DECADES, RISK_COLORS);
}

/**
 * numerator / denominator of two risks: null when both are 0 (nothing to compare),
 * Infinity when only the denominator is 0.
 */
export function riskRatio(numerator, denominator) {
  if (!Number.isFinite(numerator) || !Number.isFinite(denominator)) return null;
  if (denominator > 0) return numerator / denominator;
  return numerator > 0 ? Infinity : null;
}

/** The colour of a ratio; grey when there is nothing to compare. */
export function ratioColor(ratio) {
  if (ratio === null || ratio === undefined || Number.isNaN(ratio)) return NO_RISK_COLOR;
  if (ratio === Infinity) return RATIO_INFINITE_COLOR;
  if (ratio <= 0) return RATIO_ZERO_COLOR;
  return rampColor(Math.log10(ratio), RATIO_DECADES, RATIO_COLORS);
}

/** A CSS linear-gradient of a ramp, bottom (low) to top (high) or left to right. */
export function cssGradient(colors, direction = "to right") {
  return `linear-gradient(${direction}, ${colors.join(", ")})`;
}

/** "3.2e-5" style, or "0" / "–". */
export function formatRisk(value, digits = 2) {
  if (value === null || value === undefined || !Number.isFinite(value)) return "–";
  if (value === 0) return "0";
  return value.toExponential(digits).replace("e+", "e");
}

/** A probability or a dimensionless number: fixed for "normal" values, exponent otherwise. */
export function formatNumber(value, digits = 3) {
  if (value === null || value === undefined || !Number.isFinite(value)) return "–";
  if (value === 0) return "0";
  const abs = Math.abs(value);
  if (abs >= 1e-3 && abs < 1e5) return Number(value.toPrecision(digits)).toString();
  return value.toExponential(digits - 1).replace("e+", "e");
}

/** "×2.3" for a ratio, "∞" or "n/a". */
export function formatRatio(ratio) {
  if (ratio === null || ratio === undefined || Number.isNaN(ratio)) return "n/a";
  if (ratio === Infinity) return "∞";
  return "×" + formatNumber(ratio, 3);
}

/**
 * A volume class's label with its unit once: the label is the user's ("0.5-5", "<= 0.05 m3",
 * "1–10 m³"); " m³" is added only when it carries no volume unit, and "m3" / "m^3" are shown
 * as "m³".
 */
export function volumeLabel(label) {
  const text = String(label ?? "").trim();
  const unit = /\s*m(?:3|\^3|³)(?![\p{L}\p{N}])/gu;
  if (unit.test(text)) return text.replace(unit, " m³").trim();
  return `${text} m³`;
}
