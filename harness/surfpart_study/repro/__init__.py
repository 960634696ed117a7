"""Reproductions of the thesis: Tables 1-4 of 3.7.2 (tables; their frame
rates by shape: tables_fps; the collision percentages Eq 53 does not give:
collisions) and the figures of 3.7-3.8 (figures), each beside what the
thesis prints; the scorecard of all of them (scorecard, scorecard_rows,
run_all: `surfpart repro all`)."""
