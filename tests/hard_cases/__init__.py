"""Hard cases: inputs where the thesis' equations break down or float
arithmetic runs out, and the defined behaviour for each. The catalogue is
docs/HARD_CASES.md (name, what it stresses, thesis equation, defined
behaviour, test); the invariants every state must keep are
surfpart_study.longrun.check_invariants."""
