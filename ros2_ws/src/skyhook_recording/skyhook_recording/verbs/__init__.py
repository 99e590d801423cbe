"""The bag command-line tools, one module per verb (each with its `main`)."""
