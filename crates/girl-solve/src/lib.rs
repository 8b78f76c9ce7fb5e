//! girl-solve (under construction).
