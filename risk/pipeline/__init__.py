"""The pipeline: an analysis's chunks run on Celery workers, through to the risk history.

It sits above ``risk.qra`` because finishing an analysis writes its risk snapshots in the
transaction that marks it done (a magnitude-frequency change right after cannot slip in
between), and a scheduled re-run either recomputes the risk or starts an analysis.

- ``chunks``: run one chunk (``risk.run_chunk``), finalise its scenario and its analysis.
- ``reruns``: re-run stale sites, re-simulating only the scenarios whose inputs changed
  (``risk.rerun_stale_sites``).

Delivery is at least once (docs/adr/0001-at-least-once-chunks.md); ``risk.tasks`` only calls
these with ids. Requesting and sending an analysis is ``risk.analyses.services``'.
"""
