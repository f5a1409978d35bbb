"""Results that leave their folder: a published site, tables merged across runs and
machines, submissions re-scored by the harness."""
