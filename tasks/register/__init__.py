"""Registration of the twin onto the real cloud: preparation, twin sampling, alignment, baselines."""
