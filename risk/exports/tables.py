"""The QRA table and the F-N data as rows, and their CSV and XLSX files (pure, no Django).

One row per section x configuration x volume class, plus a section total per configuration
and a site total per configuration: the numbers of thesis table 5.4 (N_i, V, P(X:D), P(T:X),
risk) with their 95 % intervals. Column names carry their units; the XLSX adds a sheet that
describes every column and the versions the numbers came from; the CSV opens with the same
versions as comment lines (``# key: value``, read by ``pandas.read_csv(comment="#")``).
Every text cell goes through ``risk.core.spreadsheets.neutralised``: a name a spreadsheet would
evaluate as a formula is written as text.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from risk.core.spreadsheets import neutralised

__all__ = [
    "FN_COLUMNS",
    "QRA_COLUMNS",
    "risk_shown",
    "TableColumn",
    "csv_bytes",
    "fn_rows",
    "qra_rows",
    "xlsx_bytes",
]


@dataclass(frozen=True)
class TableColumn:
    """A column: its machine name (units in it), a short header and what it means."""

    name: str
    header: str
    meaning: str


QRA_COLUMNS: tuple[TableColumn, ...] = (
    TableColumn("row", "row", "'class', 'section total' or 'site total'"),
    TableColumn("section_id", "section id", "Id of the trail section (empty for the site)"),
    TableColumn("section", "section", "Name of the trail section"),
    TableColumn("fragmentation", "fragmentation", "1: fragmental rockfalls, 0: unfragmented"),
    TableColumn("fences", "fences", "1: with the fences in place, 0: natural state"),
    TableColumn("volume_class", "class", "Volume class label (m3)"),
    TableColumn("class_lower_m3", "lower (m3)", "Lower bound of the class (m3)"),
    TableColumn("class_upper_m3", "upper (m3)", "Upper bound of the class (m3); empty = open"),
    TableColumn("n_i_events_per_yr", "N_i (/yr)", "Annual frequency of events of the class"),
    TableColumn("v", "V", "Vulnerability: probability of death of a person hit (0..1)"),
    TableColumn("p_x_d", "P(X:D)", "Probability that an event reaches the section (0..1)"),
    TableColumn("p_t_x", "P(T:X)", "Probability that a person is in the affected strip (0..1)"),
    TableColumn(
        "risk_per_yr",
        "risk (/yr)",
        "Annual probability of loss of life, all visitors (see risk unit)",
    ),
    TableColumn("ci95_low_per_yr", "95 % CI low (/yr)", "Bootstrap over the batches, low end"),
    TableColumn(
        "ci95_high_per_yr",
        "95 % CI high (/yr)",
        "Bootstrap over the batches, high end, plus the exact bounds of few-hit classes",
    ),
    TableColumn("n_releases", "releases", "Simulated releases behind P(X:D)"),
    TableColumn("hits", "hits", "Releases that reached the section (f >= 1)"),
    TableColumn("upper95_per_yr", "upper bound (/yr)", "95 % upper bound on the risk (ADR 0013)"),
    TableColumn(
        "risk_shown",
        "risk as shown",
        "The risk, or '< upper bound' when no release reached the section (never 0)",
    ),
    TableColumn("expected_fatalities_per_yr", "E[fatalities] (/yr)", "Expected deaths per year"),
    TableColumn("expected_fatalities_ci95_low_per_yr", "E[fatalities] CI low", "Its 95 % low end"),
    TableColumn(
        "expected_fatalities_ci95_high_per_yr",
        "E[fatalities] CI high",
        "Its 95 % high end, plus the exact bounds of few-hit classes (ADR 0013)",
    ),
    TableColumn(
        "expected_fatalities_upper95_per_yr",
        "E[fatalities] upper bound",
        "Its 95 % upper bound; the value when not reached",
    ),
    TableColumn(
        "individual_risk_per_yr",
        "individual risk (/yr)",
        "Annual probability of death of one person walking the section trips_per_year times",
    ),
    TableColumn("individual_risk_ci95_low_per_yr", "individual risk CI low", "Its 95 % low end"),
    TableColumn(
        "individual_risk_ci95_high_per_yr",
        "individual risk CI high",
        "Its 95 % high end, plus the exact bounds of few-hit classes (ADR 0013)",
    ),
    TableColumn(
        "individual_risk_upper95_per_yr",
        "individual risk upper bound",
        "Its 95 % upper bound (the 1e-4 / 1e-6 /yr lines); the value when not reached",
    ),
    TableColumn(
        "against_lines",
        "against the lines",
        "Section and site rows: where the individual risk's 95 % interval lies against the "
        "site's stop_rule lower_line and upper_line (negligible, below, between, above, "
        "straddles, lower bound; risk.qra.acceptability)",
    ),
    TableColumn(
        "lower_bound",
        "lower bound",
        "'lower bound (fragment budget)': a fragment budget biases it low (ADR 0010)",
    ),
)

FN_COLUMNS: tuple[TableColumn, ...] = (
    TableColumn("section_id", "section id", "Id of the trail section"),
    TableColumn("section", "section", "Name of the trail section"),
    TableColumn("fragmentation", "fragmentation", "1: fragmental rockfalls, 0: unfragmented"),
    TableColumn("fences", "fences", "1: with the fences in place, 0: natural state"),
    TableColumn("n_fatalities", "N", "Number of fatalities N (persons)"),
    TableColumn(
        "f_events_per_yr", "F(>= N) (/yr)", "Annual frequency of events with N or more deaths"
    ),
)


def _flag(value: bool) -> int:
    return 1 if value else 0


def qra_rows(
    assessments: Iterable[Mapping[str, Any]], classes: Mapping[int, Mapping[str, Any]]
) -> list[dict[str, Any]]:
    """The rows of :data:`QRA_COLUMNS` from site QRA responses (one per configuration,
    ``risk.qra.selectors.site_qra``); ``classes`` maps a volume class id to its
    ``lower_m3`` / ``upper_m3`` (m3)."""
    rows: list[dict[str, Any]] = []
    for qra in assessments:
        config = qra["configuration"]
        flags = {
            "fragmentation": _flag(config["fragmentation"]),
            "fences": _flag(config["fences"]),
        }
        for section in qra["sections"]:
            where = {"section_id": section["section_id"], "section": section["name"]}
            for item in section["classes"]:
                bounds = classes.get(item["volume_class"], {})
                rows.append(
                    {
                        "row": "class",
                        **where,
                        **flags,
                        "volume_class": item["label"],
                        "class_lower_m3": bounds.get("lower_m3"),
                        "class_upper_m3": bounds.get("upper_m3"),
                        "n_i_events_per_yr": item["annual_frequency"],
                        "v": item["vulnerability"],
                        "p_x_d": item["reach_probability"],
                        "p_t_x": item["exposure"],
                        "risk_per_yr": item["risk"],
                        "ci95_low_per_yr": item["ci_low"],
                        "ci95_high_per_yr": item["ci_high"],
                        "n_releases": item["n_releases"],
                        **_bound_cells(item, "risk"),
                        **_quantity_cells(item),
                        "lower_bound": LOWER_BOUND_TEXT if item.get("lower_bound") else "",
                    }
                )
            rows.append(
                {
                    "row": "section total",
                    **where,
                    **flags,
                    "volume_class": "all",
                    "risk_per_yr": section["total_risk"],
                    "ci95_low_per_yr": section["ci_low"],
                    "ci95_high_per_yr": section["ci_high"],
                    "n_releases": section.get("n_releases"),
                    **_bound_cells(section, "total_risk"),
                    **_quantity_cells(section),
                    "against_lines": _zone(section),
                    "lower_bound": LOWER_BOUND_TEXT
                    if any(item.get("lower_bound") for item in section["classes"])
                    else "",
                }
            )
        if "total_risk" in qra and len(qra["sections"]) > 1:
            rows.append(
                {
                    "row": "site total",
                    "section": "all sections (sum)",
                    **flags,
                    "volume_class": "all",
                    "risk_per_yr": qra["total_risk"],
                    "ci95_low_per_yr": qra.get("ci_low"),
                    "ci95_high_per_yr": qra.get("ci_high"),
                    **_bound_cells(qra, "total_risk"),
                    **_quantity_cells(qra),
                    "against_lines": _zone(qra),
                    "lower_bound": LOWER_BOUND_TEXT if qra.get("lower_bound_classes") else "",
                }
            )
    return rows


#: What the tables, the panel and the report say of a number a fragment budget biases low.
LOWER_BOUND_TEXT = "lower bound (fragment budget)"


def _quantity_cells(entry: Mapping[str, Any]) -> dict[str, Any]:
    """The individual risk and the PLL of an entry with their 95 % interval and bound."""
    cells = {}
    for quantity in ("expected_fatalities", "individual_risk"):
        cells[f"{quantity}_per_yr"] = entry.get(quantity)
        cells[f"{quantity}_ci95_low_per_yr"] = entry.get(f"{quantity}_ci_low")
        cells[f"{quantity}_ci95_high_per_yr"] = entry.get(f"{quantity}_ci_high")
        cells[f"{quantity}_upper95_per_yr"] = entry.get(f"{quantity}_upper_bound")
    return cells


def _zone(entry: Mapping[str, Any]) -> str:
    """The entry's zone against the lines (``risk.qra.acceptability``), "" without one."""
    return (entry.get("acceptability") or {}).get("zone", "")


def risk_shown(entry: Mapping[str, Any], key: str = "total_risk") -> str:
    """The risk as an engineer reads it: "< 2.1e-06" when nothing was seen (its exact 95 %
    bound, ADR 0013), else the estimate."""
    if entry.get("bounded"):
        return f"< {entry['upper_bound']:.2g}"
    value = entry.get(key)
    return "" if value is None else f"{value:.3g}"


def _bound_cells(entry: Mapping[str, Any], key: str) -> dict[str, Any]:
    return {
        "hits": entry.get("hits"),
        "upper95_per_yr": entry.get("upper_bound"),
        "risk_shown": risk_shown(entry, key),
    }


def fn_rows(curves: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The rows of :data:`FN_COLUMNS` from ``risk.qra.selectors.site_fn_curves``'s curves."""
    rows = []
    for curve in curves:
        config = curve["configuration"]
        for point in curve["fn_curve"]:
            rows.append(
                {
                    "section_id": curve["section_id"],
                    "section": curve["name"],
                    "fragmentation": _flag(config["fragmentation"]),
                    "fences": _flag(config["fences"]),
                    "n_fatalities": point["fatalities"],
                    "f_events_per_yr": point["annual_frequency"],
                }
            )
    return rows


def _cell(value: Any) -> Any:
    return "" if value is None else neutralised(value)


def csv_bytes(
    columns: Sequence[TableColumn],
    rows: Iterable[Mapping[str, Any]],
    about: Sequence[tuple[str, Any]] = (),
) -> bytes:
    """UTF-8 CSV (comma, a header of the machine names; numbers in full precision), after
    one comment line ``# key: value`` per ``about`` pair (site, analysis, versions, units):
    a spreadsheet shows them as the first rows, ``pandas.read_csv(path, comment="#")`` and R's
    ``read.csv(path, comment.char = "#")`` skip them."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    for key, value in about:
        out.write(_comment_line(key, value))
    writer.writerow([c.name for c in columns])
    for row in rows:
        writer.writerow([_cell(row.get(c.name)) for c in columns])
    return out.getvalue().encode("utf-8")


def _comment_line(key: str, value: Any) -> str:
    """``# key: value`` and a newline, written as is (a quoted field would not start with
    '#'). A spreadsheet still splits it at commas and unquotes a double-quoted part, so the
    text has no double quote or line break, and each part after a comma is neutralised."""
    text = f"{key}: {'' if value is None else value}"
    text = " ".join(text.replace('"', "'").splitlines())
    return "# " + ",".join(neutralised(part) for part in text.split(",")) + "\n"


def _append(sheet, values: Sequence[Any]) -> None:
    """A row of ``sheet``; a text stays a text cell (data type "s", never a formula), with
    Excel's quote-prefix flag when it starts like a formula so that editing keeps it text."""
    from openpyxl.cell.cell import Cell

    cells = []
    for value in values:
        cell = Cell(sheet, value=value)
        if isinstance(value, str):
            cell.data_type = "s"
            if neutralised(value) != value:
                cell.quotePrefix = True
        cells.append(cell)
    sheet.append(cells)


def xlsx_bytes(
    sheets: Sequence[tuple[str, Sequence[TableColumn], Iterable[Mapping[str, Any]]]],
    about: Sequence[tuple[str, Any]] = (),
) -> bytes:
    """An XLSX workbook (openpyxl): one sheet per ``(title, columns, rows)``, each with its
    header frozen and filterable, then an "About" sheet: ``about`` (key, value) pairs and the
    meaning of every column."""
    from openpyxl import Workbook
    from openpyxl.styles import Font

    workbook = Workbook()
    workbook.remove(workbook.active)
    bold = Font(bold=True)
    for title, columns, rows in sheets:
        sheet = workbook.create_sheet(title[:31])
        sheet.append([c.name for c in columns])
        for cell in sheet[1]:
            cell.font = bold
        for row in rows:
            _append(sheet, [row.get(c.name) for c in columns])
        sheet.freeze_panes = "A2"
        sheet.auto_filter.ref = sheet.dimensions
        for index, column in enumerate(columns, start=1):
            letter = sheet.cell(row=1, column=index).column_letter
            sheet.column_dimensions[letter].width = max(10, min(28, len(column.name) + 2))
    info = workbook.create_sheet("About")
    for key, value in about:
        _append(info, [key, "" if value is None else str(value)])
    info.append([])
    info.append(["column", "header", "meaning"])
    for cell in info[info.max_row]:
        cell.font = bold
    seen = set()
    for _title, columns, _rows in sheets:
        for c in columns:
            if c.name not in seen:
                seen.add(c.name)
                _append(info, [c.name, c.header, c.meaning])
    info.column_dimensions["A"].width = 30
    info.column_dimensions["C"].width = 70
    out = io.BytesIO()
    workbook.save(out)
    return out.getvalue()
