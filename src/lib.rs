//! brainsad
