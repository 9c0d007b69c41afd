"""sl3.alfred: ALFRED data records, loaders, validation, the learning view, and the symbolic simulator."""
