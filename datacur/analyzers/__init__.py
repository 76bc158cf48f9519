"""Built-in analyzers of `datacur weights`, one module per plugin; the API is in `base`."""
