//! Retargeting source motion onto the character (in progress).
