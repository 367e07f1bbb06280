//! BVH motion capture files (in progress).
