"""cdlr_safety."""
