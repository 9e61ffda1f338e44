"""The RockRisk Django app (label ``risk``): the risk domain and the fragment-aware QRA.

One room per sub-domain, data flowing down (docs/package-map.md; enforced by ``.importlinter``):
``core`` (shared rules, file checks, the task queue), ``sites`` (a site and its inputs),
``analyses`` (scenarios, chunks, their results), ``qra`` (the risk: pure arithmetic, the QRA
of a site, its history), ``pipeline`` (chunks on Celery through to the risk history, re-runs),
``inventory`` and ``calibration``; on top ``admin``, ``api`` and ``tasks``. ``models``
re-exports every room's models for Django. The simulator is used only through its public API.
"""
