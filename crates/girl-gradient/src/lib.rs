//! girl-gradient (under construction).
