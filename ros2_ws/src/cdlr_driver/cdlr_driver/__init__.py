"""cdlr_driver."""
