"""Making records: GNG training and its cache, the backends (local processes, Ray), the
driver that alone writes the store, ``reproduce`` and single runs. May import every package
before it (the report is written at the end of ``reproduce``)."""
