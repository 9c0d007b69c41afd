"""sl3.alfred: ALFRED data records, loaders, validation, constants and the learning view (the symbolic
simulator is `sl3.sim`)."""
