//! girl-experiments (under construction).
