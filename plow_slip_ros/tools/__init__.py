"""Tools over the pipeline: bag replay, closed-loop evaluation, the paper's claims, plots."""
