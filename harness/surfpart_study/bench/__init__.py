"""Benchmarks: `surfpart bench WHAT --out DIR`. Timings live here
and never in tests; each report writes CSV, a Markdown summary and
matplotlib plots, and says which renderer and which clock made each number.

Reports (one module each):
  constraint  Table 1 set-up: constraint pass alone and with rendering (issue 4)
  pipeline    per pass at 16384 / 65536 particles, two position-image sizes (issue 5)
  effects     what each effect costs (issue 6)
  tables      frame-rate columns of Tables 1-4 and the 3.7.2 controls (issue 7)
  accuracy    error against time over the knobs (issue 7), with marching cubes
  lookups     texture-lookup microbenchmarks (issue 7)
  scaling     time against particle and atom counts (issue 7)
  approx      AMA and multipole moments of 3.8 beside the exact method (issue 8)
  distribution  evenness, coverage and frame time at 4096-262144 particles, the thesis'
              fixed sizes beside the auto sizes (issue 14)
"""
