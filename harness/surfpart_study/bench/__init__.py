"""Benchmarks: `surfpart bench WHAT --out DIR`. Timings live here
and never in tests; each report writes CSV, a Markdown summary and
matplotlib plots, and says which renderer and which clock made each number.

Reports (one module each):
  constraint  Table 1 set-up: constraint pass alone and with rendering
  pipeline    per pass at 16384 / 65536 particles, two position-image sizes
  effects     what each effect costs
  tables      frame-rate columns of Tables 1-4 and the 3.7.2 controls (the measure:
              table_frames, shared with `repro tables` and `repro all`)
  accuracy    error against time over the knobs, with marching cubes
  lookups     texture-lookup microbenchmarks
  scaling     time against particle and atom counts
  approx      AMA and multipole moments of 3.8 beside the exact method
  distribution  evenness, coverage and frame time at 4096-262144 particles, the thesis'
              fixed sizes beside the auto sizes
  vertex_order  the point passes in seeded, Morton and shuffled-Morton storage order
              ([surface] vertex_order), with the re-sort's own cost
  compute_pass2  pass 2 by a compute scatter (atomicAdd; a prototype) against the
              scatter and gather passes: time and error of the sums
"""
