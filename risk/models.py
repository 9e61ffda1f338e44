"""GeoDjango models of the risk domain (filled in by the QRA issue)."""
