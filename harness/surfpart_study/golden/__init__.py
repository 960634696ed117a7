"""Golden images: the store (golden/NAME.png + NAME.json with the renderer
that made it and its tolerance), the producers of the shipped goldens, and
the `surfpart golden` command. Regression guards, not proofs: correctness is
shown against the float64 reference."""
