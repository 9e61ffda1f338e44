"""Reading the SVG figures that ``simulator.plots`` draws (inline in admin pages)."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

SVG = "{http://www.w3.org/2000/svg}"


def figure(page: str) -> ET.Element:
    """The first matplotlib figure (an ``<svg>`` with a ``figure_1`` group) of ``page``."""
    for match in re.finditer(r"<svg[\s\S]*?</svg>", page):
        if 'id="figure_1"' in match.group(0):
            return ET.fromstring(match.group(0))
    raise AssertionError("no plotted figure in the page")


def group(svg: ET.Element, gid: str) -> ET.Element:
    """The group that draws the series ``gid``."""
    found = svg.find(f".//{SVG}g[@id='{gid}']")
    assert found is not None, f"no series {gid!r} in the figure"
    return found


def groups(svg: ET.Element, prefix: str) -> list[str]:
    """The ids of the series whose id starts with ``prefix``."""
    return [g.get("id") for g in svg.iter(f"{SVG}g") if (g.get("id") or "").startswith(prefix)]


def points(svg: ET.Element, gid: str) -> int:
    """How many markers (points) the series ``gid`` draws."""
    return len(group(svg, gid).findall(f".//{SVG}use"))


def texts(svg: ET.Element) -> list[str]:
    """Every text of the figure (titles, axis labels, tick labels, legend)."""
    return ["".join(t.itertext()) for t in svg.iter(f"{SVG}text")]
