/* Replays a BVH file through the motionwarp C ABI, one frame per mw_push, and prints one
 * event a line: "label start_frame end_frame score".
 *
 *   cargo build --release --workspace
 *   cc -std=c99 -Wall -Werror -Iinclude examples/c/replay.c -Ltarget/release -lmotionwarp -o replay
 *   LD_LIBRARY_PATH=target/release ./replay models/default.json take.bvh
 *
 * The BVH's own channel order is declared once (mw_set_channels), as a game declares its
 * skeleton's bones; the library maps it onto the model's channels by name. The frame index is
 * the BVH frame number, as `motionwarp replay` sends it to `serve`.
 */
#include "motionwarp.h"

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
    fclose(f);
    if (buf) buf[len] = '\0';
    return buf;
}

static int fail(const char *what) {
    fprintf(stderr, "replay: %s\n", what);
    return 1;
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s MODEL.json TAKE.bvh\n", argv[0]);
        return 2;
    }
    mw_recognizer *r = mw_open(argv[1]);
    if (!r) return fail(mw_last_error());

    tokens t = {read_file(argv[2]), NULL};
    if (!t.text) return fail("cannot read the BVH file");
    t.next = t.text;

    /* HIERARCHY: "Joint.Channel" for every CHANNELS entry, in file order. */
    enum { MAX_DEPTH = 64, NAME = 128 };
    char stack[MAX_DEPTH][NAME];
    char pending[NAME] = "";
    int depth = 0;
    size_t width = 0, cap = 64;
    char **names = malloc(cap * sizeof *names);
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
            long k = strtol(tok, NULL, 10);
            for (long i = 0; i < k; i++) {
                if (!(tok = token(&t))) return fail("truncated CHANNELS");
                if (width == cap) names = realloc(names, (cap *= 2) * sizeof *names);
                size_t len = strlen(stack[depth - 1]) + 1 + strlen(tok) + 1;
                names[width] = malloc(len);
                snprintf(names[width], len, "%s.%s", stack[depth - 1], tok);
                width++;
            }
        }
    }
    if (!tok) return fail("no MOTION section");
    /* "Frames: N" then "Frame Time: T" */
    long frames = -1;
    while ((tok = token(&t)) && strcmp(tok, "Time:") != 0)
        if (!strcmp(tok, "Frames:") && (tok = token(&t))) frames = strtol(tok, NULL, 10);
    if (!tok || frames < 0 || !token(&t)) return fail("bad MOTION header");

    if (mw_set_channels(r, (const char *const *)names, width) < 0) return fail(mw_last_error());

    float *frame = malloc(width * sizeof *frame);
    mw_event ev;
    for (long f = 0; f < frames; f++) {
        for (size_t c = 0; c < width; c++) {
            if (!(tok = token(&t))) return fail("fewer values than Frames: says");
            frame[c] = strtof(tok, NULL);
        }
        int got = mw_push(r, frame, width, (int64_t)f, &ev);
        if (got < 0) return fail(mw_last_error());
        if (got == 1)
            printf("%s %lld %lld %.9g\n", ev.label, (long long)ev.start_frame,
                   (long long)ev.end_frame, ev.score);
    }
    int got;
    while ((got = mw_flush(r, &ev)) == 1)
        printf("%s %lld %lld %.9g\n", ev.label, (long long)ev.start_frame,
               (long long)ev.end_frame, ev.score);
    if (got < 0) return fail(mw_last_error());

    mw_close(r);
    for (size_t c = 0; c < width; c++) free(names[c]);
    free(names);
    free(frame);
    free(t.text);
    return 0;
}
