"""Studies of many runs: compare strategies on one task, sweep a task field, search each
strategy's limit along a field (stress), with the resumable run store and the workers (local
processes or a Dask cluster) that execute them."""
