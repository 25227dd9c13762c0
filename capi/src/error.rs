//! The thread-local last error and the boundary guard: every entry point runs its body through
//! [`guard`], so a failure becomes the entry point's failure value plus a message, and a panic
//! never unwinds into C.

use std::cell::RefCell;
use std::ffi::c_char;
use std::fmt::{self, Write};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Longest message kept, NUL included; longer ones are cut at a character boundary.
const CAPACITY: usize = 1024;

thread_local! {
    // A fixed buffer rather than a `CString`: recording an error allocates nothing, so even
    // the failing paths of `mw_push` stay off the allocator. `const`: no lazy initialisation.
    static LAST: RefCell<[u8; CAPACITY]> = const { RefCell::new([0; CAPACITY]) };
}

/// Why a call failed. Most variants carry no heap data, so recording them allocates nothing.
#[derive(Debug)]
pub(crate) enum Failure {
    /// A pointer argument was NULL: (function, argument).
    Null(&'static str, &'static str),
    /// A frame's value count differs from what the recogniser takes.
    Width {
        got: usize,
        want: usize,
        /// Whether `want` is the sender's declared channel count (else the model's).
        declared: bool,
    },
    /// A frame value is NaN or infinite: (0-based position, value).
    NotFinite(usize, f32),
    /// An earlier call panicked on this handle; its state cannot be trusted.
    Poisoned,
    /// The channels `mw_set_channels` declared were refused (too many of the model's missing).
    Refused,
    /// Anything else, already worded.
    Message(String),
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Failure::Null(func, arg) => write!(f, "{func}: {arg} is NULL"),
            Failure::Width {
                got,
                want,
                declared: true,
            } => write!(
                f,
                "mw_push: frame of {got} values, but mw_set_channels declared {want} channels"
            ),
            Failure::Width { got, want, .. } => write!(
                f,
                "mw_push: frame of {got} values, but the model has {want} channels \
                 (declare the sender's own order with mw_set_channels)"
            ),
            Failure::NotFinite(i, x) => {
                write!(f, "mw_push: value {i} is {x}, expected a finite number")
            }
            Failure::Refused => f.write_str(
                "mw_push: the channels given to mw_set_channels were refused (they lack too \
                 many of the model's channels); declare a usable order first",
            ),
            Failure::Poisoned => f.write_str(
                "this recogniser panicked in an earlier call and cannot be used: mw_close it",
            ),
            Failure::Message(m) => f.write_str(m),
        }
    }
}

/// Writes into a byte buffer, keeping the last byte for the NUL and cutting at a character
/// boundary when the message does not fit.
struct Truncating<'a> {
    buf: &'a mut [u8],
    len: usize,
}

impl Write for Truncating<'_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let room = self.buf.len() - 1 - self.len;
        let mut take = s.len().min(room);
        while !s.is_char_boundary(take) {
            take -= 1;
        }
        self.buf[self.len..self.len + take].copy_from_slice(&s.as_bytes()[..take]);
        self.len += take;
        Ok(())
    }
}

/// Records `message` as this thread's last error. NUL bytes in it become spaces, so C sees
/// the whole message.
pub(crate) fn set(message: &dyn fmt::Display) {
    let _ = LAST.try_with(|b| {
        let Ok(mut b) = b.try_borrow_mut() else {
            return;
        };
        let mut w = Truncating {
            buf: &mut b[..],
            len: 0,
        };
        let _ = write!(w, "{message}");
        let len = w.len.max(1);
        if w.len == 0 {
            // "non-empty after a failure", whatever the message was
            b[0] = b'?';
        }
        for c in &mut b[..len] {
            if *c == 0 {
                *c = b' ';
            }
        }
        b[len] = 0;
    });
}

/// This thread's last error, NUL-terminated; "" before any failure.
pub(crate) fn last() -> *const c_char {
    LAST.try_with(|b| b.as_ptr() as *const c_char)
        .unwrap_or(c"".as_ptr())
}

/// Runs an entry point's body: `Ok(v)` is returned as is; a [`Failure`] or a panic records a
/// message and returns `failed`.
pub(crate) fn guard<T>(func: &str, failed: T, body: impl FnOnce() -> Result<T, Failure>) -> T {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(v)) => v,
        Ok(Err(f)) => {
            set(&f);
            failed
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .copied()
                .or_else(|| payload.downcast_ref::<String>().map(String::as_str))
                .unwrap_or("(no message)");
            set(&format_args!("{func}: internal error (panic): {what}"));
            failed
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CStr;

    fn last_str() -> String {
        unsafe { CStr::from_ptr(last()) }
            .to_str()
            .unwrap()
            .to_owned()
    }

    #[test]
    fn a_panic_becomes_the_failure_value_and_a_message() {
        let v = guard("mw_test", -1, || -> Result<i32, Failure> {
            panic!("boom {}", 7)
        });
        assert_eq!(v, -1);
        assert_eq!(last_str(), "mw_test: internal error (panic): boom 7");
        let v = guard("mw_test", -1, || -> Result<i32, Failure> {
            panic!("static")
        });
        assert_eq!(v, -1);
        assert!(last_str().ends_with("(panic): static"), "{}", last_str());
    }

    #[test]
    fn long_messages_are_cut_at_a_character_boundary_and_nuls_replaced() {
        let long = "é".repeat(CAPACITY);
        set(&long);
        let s = last_str();
        assert!(s.len() < CAPACITY && s.len() >= CAPACITY - 2, "{}", s.len());
        assert!(s.chars().all(|c| c == 'é'));
        set(&"a\0b");
        assert_eq!(last_str(), "a b");
        set(&"");
        assert_eq!(last_str(), "?");
    }

    #[test]
    fn each_thread_has_its_own_message() {
        set(&"main thread");
        std::thread::spawn(|| {
            assert_eq!(last_str(), "");
            set(&"other thread");
        })
        .join()
        .unwrap();
        assert_eq!(last_str(), "main thread");
    }
}
