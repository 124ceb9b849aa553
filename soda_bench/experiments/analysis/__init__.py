"""Reading records: the report and its figures, the statistics (IQM, bootstrap intervals,
probability of improvement), ``compare`` across sources, the learned criterion and the
paper's numbers. May import :mod:`..lineup`, :mod:`..design` and :mod:`..records`; never
runs anything."""
