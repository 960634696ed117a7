"""Reproductions of the thesis: Tables 1-4 of 3.7.2 (tables) and the figures
of 3.7-3.8 (figures), each beside what the thesis prints."""
