"""The engine: the content-addressed artifact store, stages and their cache keys, the stage runner, Prefect."""
