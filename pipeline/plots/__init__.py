"""Figures (matplotlib): plain data in, a Figure out; stages save them."""
