"""Pure stage functions: typed artifacts in, typed artifact out; no Prefect, no file paths, no printing."""
