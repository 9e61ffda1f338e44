"""Analyses: the scenario matrix of a site and the results of its simulation.

``models`` (Analysis, Scenario, Chunk, the result tables), ``services`` (the scenario matrix,
requesting an analysis, sending its chunks by task name), ``fingerprints`` (what a scenario's
simulation depends on), ``inputs`` (what the simulator is given), ``reach`` (crossings to
P_f(X/D) and W_f, pure), ``results`` (storing, aggregating and copying result rows),
``storage`` (the scenario's files) and ``selectors`` (progress, scenarios, map layers).
"""
