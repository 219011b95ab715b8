"""`twinframe ui`: a read-only local web server over the store (run list, run and batch pages, lineage, diffs)."""
