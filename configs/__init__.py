"""Example run configs users copy, and the data the code reads: knowledge/ (the task knowledge base) and
arms/ (arm models), which ship inside the package as twinframe.configs."""
