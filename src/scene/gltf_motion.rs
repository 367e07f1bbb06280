//! glTF 2.0 animations (in progress).
