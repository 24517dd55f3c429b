//! Monte Carlo over process tolerances (in progress).
