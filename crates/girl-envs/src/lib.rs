//! girl-envs (under construction).
