/*
 * fmeval helpers for the evaluation driver (scripts/eval.sh):
 *
 *   fmeval face OUT.fmf [--seed S]
 *       the procedural user (fmf_face_synth), the same file `fmface synth`
 *       writes; eval uses it when fmface is built without its synth command.
 *   fmeval pts-csv OUT.csv --frames A-B [--start N] PATTERN
 *       a ground-truth CSV (frame,x0,y0,...) from one .pts file per frame,
 *       PATTERN a printf pattern with one integer, e.g. dir/franck_%05d.pts;
 *       the frame column counts from N (default A), e.g. 0 to match a tracker
 *       that numbers a folder of images from 0.
 */
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "face/face.h"
#include "face/procedural.h"
#include "fmeval.h"
#include "io/number.h"
#include "io/outfile.h"
#include "io/pts.h"

int fmeval_face_main(int argc, char **argv)
{
    const char *out = NULL;
    unsigned long seed = 1;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
            printf("usage: fmeval face OUT.fmf [--seed S]\n"
                   "Writes the procedural head (seed S, default 1) as a face model.\n");
            return 0;
        } else if (!strcmp(argv[i], "--seed") && i + 1 < argc) {
            char *end;
            errno = 0;
            seed = strtoul(argv[++i], &end, 0);
            if (*end || !argv[i][0] || errno || seed > 0xFFFFFFFFul) {
                fprintf(stderr, "fmeval face: --seed wants an unsigned 32-bit integer, got '%s'\n", argv[i]);
                return 2;
            }
        } else if (argv[i][0] == '-' && argv[i][1]) {
            fprintf(stderr, "fmeval face: unknown or incomplete option '%s'\n", argv[i]);
            return 2;
        } else if (!out) {
            out = argv[i];
        } else {
            fprintf(stderr, "fmeval face: unexpected argument '%s'\n", argv[i]);
            return 2;
        }
    }
    if (!out) {
        fprintf(stderr, "usage: fmeval face OUT.fmf [--seed S]\n");
        return 2;
    }
    fmf_face f;
    char err[512];
    fmf_face_init(&f);
    fmio_out *o = NULL;
    fm_status st = fmio_out_open(out, 0, &o, err, sizeof err);
    if (st == FM_OK)
        st = fmf_face_synth(&f, (uint32_t)seed, err, sizeof err);
    if (st == FM_OK)
        st = fmf_face_write_stream(&f, fmio_out_file(o), out, err, sizeof err);
    if (st == FM_OK)
        st = fmio_out_commit(o, err, sizeof err);
    else
        fmio_out_discard(o);
    fmf_face_free(&f);
    if (st != FM_OK) {
        fprintf(stderr, "fmeval face: %s\n", err);
        return 1;
    }
    return 0;
}

/* The pattern must hold exactly one integer conversion (%d, %05d, ...) and no other '%'. */
static int pattern_ok(const char *p)
{
    int conv = 0;
    for (; *p; p++) {
        if (*p != '%')
            continue;
        if (p[1] == '%') {
            p++;
            continue;
        }
        p++;
        while (*p >= '0' && *p <= '9')
            p++;
        if (*p != 'd')
            return 0;
        conv++;
    }
    return conv == 1;
}

int fmeval_pts_csv_main(int argc, char **argv)
{
    const char *out = NULL, *pattern = NULL;
    long a = -1, b = -1, start = -1;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
            printf("usage: fmeval pts-csv OUT.csv --frames A-B [--start N] PATTERN\n"
                   "Writes frame,x0,y0,... with one row per frame A..B from the .pts file\n"
                   "PATTERN (a printf pattern with one integer, e.g. dir/franck_%%05d.pts).\n"
                   "The frame column counts from N (default A).\n");
            return 0;
        } else if (!strcmp(argv[i], "--frames") && i + 1 < argc) {
            if (sscanf(argv[++i], "%ld-%ld", &a, &b) != 2 || a < 0 || b < a) {
                fprintf(stderr, "fmeval pts-csv: --frames wants A-B with 0 <= A <= B, got '%s'\n", argv[i]);
                return 2;
            }
        } else if (!strcmp(argv[i], "--start") && i + 1 < argc) {
            if (!fmio_parse_long(argv[++i], 0, LONG_MAX, &start)) {
                fprintf(stderr, "fmeval pts-csv: --start wants a frame number >= 0, got '%s'\n", argv[i]);
                return 2;
            }
        } else if (argv[i][0] == '-' && argv[i][1]) {
            fprintf(stderr, "fmeval pts-csv: unknown or incomplete option '%s'\n", argv[i]);
            return 2;
        } else if (!out) {
            out = argv[i];
        } else if (!pattern) {
            pattern = argv[i];
        } else {
            fprintf(stderr, "fmeval pts-csv: unexpected argument '%s'\n", argv[i]);
            return 2;
        }
    }
    if (!out || !pattern || a < 0) {
        fprintf(stderr, "usage: fmeval pts-csv OUT.csv --frames A-B [--start N] PATTERN\n");
        return 2;
    }
    if (!pattern_ok(pattern)) {
        fprintf(stderr, "fmeval pts-csv: PATTERN '%s' needs exactly one %%d-style conversion\n", pattern);
        return 2;
    }
    char oerr[512];
    fmio_out *o;
    if (fmio_out_open(out, 0, &o, oerr, sizeof oerr) != FM_OK) {
        fprintf(stderr, "fmeval pts-csv: %s\n", oerr);
        return 1;
    }
    FILE *f = fmio_out_file(o);
    int n_first = 0, rc = 0;
    for (long fr = a; fr <= b && rc == 0; fr++) {
        char path[4096], err[512];
        snprintf(path, sizeof path, pattern, (int)fr);
        float *xy = NULL;
        int n = 0;
        if (fmio_pts_read(path, n_first, &xy, &n, err, sizeof err) != FM_OK) {
            fprintf(stderr, "fmeval pts-csv: %s\n", err);
            rc = 1;
            break;
        }
        if (fr == a) {
            n_first = n;
            fprintf(f, "frame");
            for (int k = 0; k < n; k++)
                fprintf(f, ",x%d,y%d", k, k);
            fprintf(f, "\n");
        }
        fprintf(f, "%ld", fr - a + (start >= 0 ? start : a));
        for (int k = 0; k < n; k++)
            fprintf(f, ",%.9g,%.9g", xy[2 * k], xy[2 * k + 1]);
        fprintf(f, "\n");
        free(xy);
    }
    if (rc) {
        fmio_out_discard(o); /* an old OUT.csv stays */
    } else if (fmio_out_commit(o, oerr, sizeof oerr) != FM_OK) {
        fprintf(stderr, "fmeval pts-csv: %s\n", oerr);
        rc = 1;
    }
    return rc;
}
