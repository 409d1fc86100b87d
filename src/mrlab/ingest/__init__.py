"""Ingest: uploads (CSV, Parquet, JSON Lines, .mat, MCAP, DICOM) into one MCAP run each.

Parsers sit behind one port (`ingest.sources.open_source`), registered by format; the
pipeline (`ingest.pipeline`) checks, converts to SI, writes the MCAP atomically and
commits the catalog.
"""
