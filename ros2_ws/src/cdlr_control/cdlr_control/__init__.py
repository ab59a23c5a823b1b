"""cdlr_control."""
