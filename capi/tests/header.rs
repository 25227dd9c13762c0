//! `include/motionwarp.h` is what cbindgen makes of `capi/src` today: a change of the ABI
//! without the header (or the reverse) fails here. `MOTIONWARP_BLESS=1 cargo test -p
//! motionwarp-capi --test header` rewrites the file after a deliberate change.

use std::path::Path;

#[test]
fn the_checked_in_header_is_the_generated_one() {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(crate_dir.join("cbindgen.toml")).unwrap();
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        .with_src(crate_dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen reads capi/src")
        .write(&mut generated);
    let generated = String::from_utf8(generated).unwrap();
    let path = crate_dir.join("../include/motionwarp.h");
    if std::env::var_os("MOTIONWARP_BLESS").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let checked_in = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        checked_in == generated,
        "include/motionwarp.h differs from what capi/src declares; after a deliberate ABI \
         change run MOTIONWARP_BLESS=1 cargo test -p motionwarp-capi --test header.\n\
         --- generated ---\n{generated}"
    );
    // The names the issue fixed, so the blessing cannot silently drop one.
    for name in [
        "typedef struct mw_recognizer mw_recognizer;",
        "char label[64];",
        "mw_recognizer *mw_open(const char *model_path);",
        "const char *mw_last_error(void);",
        "size_t mw_channels(const mw_recognizer *r);",
        "const char *mw_channel_name(const mw_recognizer *r, size_t i);",
        "int mw_push(mw_recognizer *r, const float *frame, size_t n, int64_t index, mw_event *out);",
        "int mw_flush(mw_recognizer *r, mw_event *out);",
        "int mw_set_rate(mw_recognizer *r, double fps);",
        "void mw_close(mw_recognizer *r);",
        "#define MW_SPOTTING_SEGMENTS 0",
        "#define MW_SPOTTING_WINDOWS 1",
        "uint32_t spotting;",
    ] {
        assert!(generated.contains(name), "the header lacks {name:?}");
    }
}
