"""sl3.evaluate: offline, online and end-to-end evaluation; the report."""
