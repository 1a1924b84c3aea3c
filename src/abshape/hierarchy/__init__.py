"""Top-down training across the levels of an abstraction hierarchy."""
