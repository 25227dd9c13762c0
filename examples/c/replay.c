/* Replays a BVH file through the motionwarp C ABI, one frame per mw_push, and prints one
 * event a line: "label start_frame end_frame score".
 *
 *   cargo build --release --workspace
 *   cc -std=c99 -Wall -Werror -Iinclude examples/c/replay.c -Ltarget/release -lmotionwarp -o target/replay
 *   LD_LIBRARY_PATH=target/release target/replay models/default.json take.bvh
 *
 * The BVH's own channel order is declared once (mw_set_channels), as a game declares its
 * skeleton's bones; the library maps it onto the model's channels by name. The frame index is
 * the BVH frame number, as `motionwarp replay` sends it to `serve`. Every call's result is
 * checked: a file of another skeleton (the model's channels missing), at another frame rate
 * than the model's, or malformed is a message on stderr and exit status 1.
 */
#include "motionwarp.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Whitespace-separated tokens of a whole file, in place. */
typedef struct {
    char *text;
    char *next;
} tokens;

static char *token(tokens *t) {
    char *p = t->next;
    while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n') p++;
    if (*p == '\0') return NULL;
    char *start = p;
    while (*p && *p != ' ' && *p != '\t' && *p != '\r' && *p != '\n') p++;
    if (*p) *p++ = '\0';
    t->next = p;
    return start;
}

/* The whole file, NUL-terminated; NULL (errno set) when it cannot be read. */
static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    size_t cap = 1 << 16, len = 0;
    char *buf = malloc(cap);
    size_t got;
    while (buf && (got = fread(buf + len, 1, cap - len - 1, f)) > 0) {
        len += got;
        if (cap - len - 1 == 0) {
            char *bigger = realloc(buf, cap *= 2);
            if (!bigger) free(buf);
            buf = bigger;
        }
    }
    int bad = ferror(f);
    fclose(f);
    if (buf && bad) {
        free(buf);
        errno = EIO;
        return NULL;
    }
    if (buf) buf[len] = '\0';
    return buf;
}

static const char *take_path = "";

/* The message, naming the file, and exit status 1. */
static int fail(const char *what) {
    fprintf(stderr, "replay: %s: %s\n", take_path, what);
    return 1;
}

/* A whole token as a number; 0 when it is not one. */
static int number(const char *tok, double *out) {
    char *end;
    errno = 0;
    *out = strtod(tok, &end);
    return end != tok && *end == '\0' && errno == 0 && isfinite(*out);
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s MODEL.json TAKE.bvh\n", argv[0]);
        return 2;
    }
    take_path = argv[2];
    mw_recognizer *r = mw_open(argv[1]);
    if (!r) {
        fprintf(stderr, "replay: %s\n", mw_last_error());
        return 1;
    }

    tokens t = {read_file(argv[2]), NULL};
    if (!t.text) return fail(strerror(errno));
    t.next = t.text;

    /* HIERARCHY: "Joint.Channel" for every CHANNELS entry, in file order. */
    enum { MAX_DEPTH = 64, NAME = 128 };
    char stack[MAX_DEPTH][NAME];
    char pending[NAME] = "";
    int depth = 0;
    size_t width = 0, cap = 64;
    char **names = malloc(cap * sizeof *names);
    if (!names) return fail("out of memory");
    char *tok;
    while ((tok = token(&t)) && strcmp(tok, "MOTION") != 0) {
        if (!strcmp(tok, "ROOT") || !strcmp(tok, "JOINT")) {
            if (!(tok = token(&t))) return fail("truncated hierarchy");
            snprintf(pending, NAME, "%s", tok);
        } else if (!strcmp(tok, "End")) {
            token(&t); /* "Site" */
            snprintf(pending, NAME, "End Site");
        } else if (!strcmp(tok, "{")) {
            if (depth == MAX_DEPTH) return fail("hierarchy too deep");
            memcpy(stack[depth++], pending, NAME);
        } else if (!strcmp(tok, "}")) {
            if (depth == 0) return fail("unbalanced braces");
            depth--;
        } else if (!strcmp(tok, "CHANNELS")) {
            if (depth == 0 || !(tok = token(&t))) return fail("CHANNELS outside a joint");
            double k;
            if (!number(tok, &k) || k < 0 || k > 64 || k != (long)k)
                return fail("CHANNELS without a channel count");
            for (long i = 0; i < (long)k; i++) {
                if (!(tok = token(&t))) return fail("truncated CHANNELS");
                if (width == cap) {
                    char **bigger = realloc(names, (cap *= 2) * sizeof *names);
                    if (!bigger) return fail("out of memory");
                    names = bigger;
                }
                size_t len = strlen(stack[depth - 1]) + 1 + strlen(tok) + 1;
                names[width] = malloc(len);
                if (!names[width]) return fail("out of memory");
                snprintf(names[width], len, "%s.%s", stack[depth - 1], tok);
                width++;
            }
        }
    }
    if (!tok) return fail("no MOTION section");
    if (width == 0) return fail("no CHANNELS in the hierarchy");
    /* "Frames: N" then "Frame Time: T" */
    double frames = -1, frame_time = 0;
    while ((tok = token(&t)) && strcmp(tok, "Time:") != 0)
        if (!strcmp(tok, "Frames:") && (!(tok = token(&t)) || !number(tok, &frames)))
            return fail("bad Frames: line");
    if (!tok || frames < 0 || frames != (long)frames || !(tok = token(&t)) ||
        !number(tok, &frame_time) || frame_time <= 0)
        return fail("bad MOTION header (Frames: N, then Frame Time: seconds)");

    /* The model's rate: this example does not resample (`motionwarp replay --fps` and
     * `serve` do), so a take at another rate would be read faster or slower. */
    double model_time = mw_frame_time(r);
    double off = frame_time - model_time;
    if (off > 1e-3 * model_time || off < -1e-3 * model_time) {
        char msg[160];
        snprintf(msg, sizeof msg, "%.3f fps, the model %.3f fps: resample the take to the model's rate",
                 1.0 / frame_time, 1.0 / model_time);
        return fail(msg);
    }

    int lacking = mw_set_channels(r, (const char *const *)names, width);
    if (lacking < 0) return fail(mw_last_error());
    if (lacking > 0) {
        /* Missing channels would read 0: a file of another skeleton gives no labels. */
        fprintf(stderr, "replay: %s: lacks %d of the model's %zu channels:", take_path, lacking,
                mw_channels(r));
        int shown = 0;
        for (size_t m = 0; m < mw_channels(r) && shown < 5; m++) {
            const char *want = mw_channel_name(r, m);
            int found = 0;
            for (size_t c = 0; c < width && !found; c++) found = !strcmp(names[c], want);
            if (!found) fprintf(stderr, "%s %s", shown++ ? "," : "", want);
        }
        fprintf(stderr, "%s (another skeleton?)\n", lacking > shown ? ", ..." : "");
        return 1;
    }

    float *frame = malloc(width * sizeof *frame);
    if (!frame) return fail("out of memory");
    mw_event ev;
    for (long f = 0; f < (long)frames; f++) {
        for (size_t c = 0; c < width; c++) {
            double v;
            if (!(tok = token(&t))) return fail("fewer values than Frames: says");
            if (!number(tok, &v)) {
                char msg[160];
                snprintf(msg, sizeof msg, "frame %ld, value %zu: \"%.40s\" is not a number", f,
                         c + 1, tok);
                return fail(msg);
            }
            frame[c] = (float)v;
        }
        int got = mw_push(r, frame, width, (int64_t)f, &ev);
        if (got < 0) return fail(mw_last_error());
        if (got == 1 && printf("%s %lld %lld %.9g\n", ev.label, (long long)ev.start_frame,
                               (long long)ev.end_frame, ev.score) < 0)
            return fail("cannot write to stdout");
    }
    if (token(&t)) return fail("more values than Frames: says");
    int got;
    while ((got = mw_flush(r, &ev)) == 1)
        if (printf("%s %lld %lld %.9g\n", ev.label, (long long)ev.start_frame,
                   (long long)ev.end_frame, ev.score) < 0)
            return fail("cannot write to stdout");
    if (got < 0) return fail(mw_last_error());
    if (fflush(stdout) != 0) return fail("cannot write to stdout");

    mw_close(r);
    for (size_t c = 0; c < width; c++) free(names[c]);
    free(names);
    free(frame);
    free(t.text);
    return 0;
}
