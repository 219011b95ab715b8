"""Report pages for people: one self-contained HTML page per run, per pointing run and per batch."""
