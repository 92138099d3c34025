//! Writing images. (Being written.)
