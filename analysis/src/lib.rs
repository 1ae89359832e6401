//! Statistics and reports for Mien (issues 3 and 4).
