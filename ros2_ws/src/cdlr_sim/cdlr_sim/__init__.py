"""cdlr_sim."""
