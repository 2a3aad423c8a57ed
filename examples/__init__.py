"""Examples of etcnet's extension points (not shipped: run from the repository)."""
