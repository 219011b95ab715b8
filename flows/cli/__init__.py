"""The command line: `twinframe run|status|artifacts|batch|capture|arm|point|doctor|prefect`."""
