//! Enclosing ellipses fitted to obstacles (minimum-area ellipses, inflation, merging).
