"""Real device drivers; each imports its optional library lazily, inside the driver."""
