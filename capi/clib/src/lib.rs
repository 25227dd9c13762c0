//! `libmotionwarp.so` / `libmotionwarp.a`: the C ABI of `motionwarp-capi` (`capi/src`) under
//! the name C programs link (`-lmotionwarp`). A cdylib or staticlib exports every C symbol of
//! the crates it links, so this re-export is the whole library.

pub use motionwarp_capi::*;
