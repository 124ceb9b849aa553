"""Measuring tools: ``soda-bench bench`` (speed, with the ratio to raw MuJoCo), the casters
compared (``python -m soda_bench.measure.verify``) and ``soda-bench project`` (what an
experiment will cost, from measured runs). They measure everything else, so they sit above
it all but the command line."""
