"""Stage 5, results: what a run leaves on disk, written atomically.

- :mod:`.columns`: every column of ``timeseries.parquet``, declared once (unit, frame);
- :mod:`.outputs`: ``summary.json`` and ``timeseries.parquet``, temporary name then rename.
"""
