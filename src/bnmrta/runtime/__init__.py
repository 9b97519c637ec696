"""bnmrta."""
