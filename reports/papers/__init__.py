"""The two papers' experiments as tables and figures, and putting them into the docs pages."""
