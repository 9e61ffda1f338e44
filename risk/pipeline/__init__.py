"""The pipeline: an analysis's chunks run on Celery workers, through to the risk history.

It sits above ``risk.qra`` because the stop rule reads the risk of each round and finishing
an analysis writes its risk snapshots in the transaction that marks it done (a
magnitude-frequency change right after cannot slip in between).

- ``control``: start (estimate, reuse, confirm), cancel and resume an analysis.
- ``planning``: a scenario's next round, in chunks sized by their expected cost.
- ``dispatch``: chunks to the workers, a bounded number in flight, round robin over analyses.
- ``chunks``: run one chunk (``risk.run_chunk``) and store it once; ``heartbeat`` while it runs.
- ``finishing``: the end of a round (the stop rule), of a scenario, of an analysis.
- ``watchdog``: lost chunks sent again, exhausted ones failed (``risk.pipeline_watchdog``).
- ``reruns``: re-run stale sites, re-simulating only the scenarios whose inputs changed
  (``risk.rerun_stale_sites``).

Delivery is at least once (docs/adr/0001-at-least-once-chunks.md); faults and recovery:
docs/adr/0012-faults-and-recovery.md; rounds and the stop rule: docs/adr/0011. ``risk.tasks``
only calls these with ids.
"""
