"""surfpart_study: what reproduces, measures and guards the surfpart library.
It imports the library; the library never imports it (checked by
import-linter, .importlinter).

  reference   float64 NumPy versions of the thesis' equations (approximations
              and the hash included): the independent side of every test
  measures    residual, evenness, recall, coverage, area
  compare     image comparison and failure images
  golden      the golden-image store, its producers and command
  thesis      the thesis' tables and stated figures (data/thesis/)
  repro       Tables 1-4 and the figures, ours beside the thesis'
  bench       the benchmark reports (timings live there, never in tests)
  longrun     the long runs of the hard-case catalogue
  plots       matplotlib on the Agg backend
  cli         the study's `surfpart` commands
"""
