"""The sensitivity plot of a calibration (thesis Fig. 5.15), an inline SVG drawn by
``simulator.plots``."""

from __future__ import annotations

import math

from simulator import plots
from simulator.calibration.objective import EPSILON_CRITERIA

_COLOURS = {"rbsd": "#1f77b4", "runout": "#d62728", "cumulative_volume": "#2ca02c"}
_LABELS = {"rbsd": "RBSD", "runout": "runout", "cumulative_volume": "cum. volume"}


def sensitivity_svg(sensitivity: dict, *, columns: int = 5, panel_w: int = 190,
                    panel_h: int = 150) -> str:
    """Small multiples (thesis Fig. 5.15): per parameter, the three epsilons (log scale, one
    range for all panels) against its value, the best value dashed. Returns an ``<svg>``
    string; the line of criterion ``k`` of parameter ``name`` is the group
    ``epsilon-<k>-<name>``, the best value's marker ``best-<name>``. Sizes in px."""
    names = list(sensitivity)
    if not names:
        return plots.figure_svg([])
    vals = [v for s in sensitivity.values() for k in EPSILON_CRITERIA for v in s[k]
            if v is not None and v > 0]
    ymin = math.floor(math.log10(min(vals))) if vals else -3
    ymax = math.ceil(math.log10(max(vals))) if vals else 0
    if ymax <= ymin:
        ymax = ymin + 1
    floor = 10.0 ** ymin  # an epsilon of 0 is drawn on the axis
    panels = []
    for name in names:
        s = sensitivity[name]
        series = []
        for k in EPSILON_CRITERIA:
            pts = [(x, max(e, floor)) for x, e in zip(s["values"], s[k], strict=True)
                   if e is not None]
            if pts:
                series.append(plots.Series([x for x, _ in pts], [e for _, e in pts],
                                           gid=f"epsilon-{k}-{name}", color=_COLOURS[k],
                                           marker="o", marker_size=3.0))
        panels.append(plots.Panel(series, title=name, log_y=True,
                                  y_limits=(10.0 ** ymin, 10.0 ** ymax),
                                  vlines=[(s["best"], f"best-{name}")]))
    legend = [(_COLOURS[k], f"epsilon {_LABELS[k]}", "-") for k in EPSILON_CRITERIA]
    legend.append(("#555555", "best set", "--"))
    return plots.figure_svg(panels, columns=columns, panel_size=(panel_w / 100, panel_h / 100),
                            legend=legend,
                            description="Sensitivity of the epsilons to each parameter")
