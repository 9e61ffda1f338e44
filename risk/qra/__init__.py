"""The fragment-aware QRA: pure arithmetic, the QRA of a site, and its history.

Pure, no Django (an import-linter contract): ``exposure``, ``engine``, ``uncertainty``,
``fences``. On the database: ``assessment`` (a site's QRA from its stored inputs), ``selectors``
(what the API serves), ``models`` and ``snapshots`` (the risk history, RiskSnapshot rows).
"""
