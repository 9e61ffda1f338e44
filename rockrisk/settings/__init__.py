"""Settings: ``base`` (shared, read from the environment), ``local``, ``test``, ``production``."""
