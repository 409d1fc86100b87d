"""Run storage: MCAP files (`store.mcap`), the run file store (`store.files`) and the
SQL catalog (`store.catalog`)."""
