"""Ingest: uploads (CSV, Parquet, JSON Lines, .mat, MCAP, DICOM) into one MCAP run each.

Parsers sit behind one port (`ingest.sources.open_source`), registered by format; the
converters (`ingest.pipeline.write_run_file`) check, convert to SI and write the run
MCAP to a temp file. Publishing and cataloguing it is the service's (`services.ingest`,
`services.publish`).
"""
