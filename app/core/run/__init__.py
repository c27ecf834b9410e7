"""Where runs happen: a child process per worker (isolated), executors that place work on them or on a
dask cluster, and the clusters themselves."""
