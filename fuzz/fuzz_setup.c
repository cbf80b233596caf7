/*
 * fuzz_setup.c - a setup directory (docs/setup-directory.md) through
 * fmio_setup_read and fmio_setup_load_image, as fmtrain reads one.
 *
 * The input is a small archive of the folder's files, text-friendly so that
 * seeds are readable and mutations of one file keep the others:
 *     === setup.ini\n<its bytes>\n=== manifest.tsv\n<its bytes>\n=== a.pts\n...
 * A line "=== NAME" starts a file NAME (letters, digits, '.', '_', '-', not
 * starting with '.', at most 40 characters; an invalid name drops the file)
 * and its contents run to the newline before the next such line. At most 32
 * files; bytes before the first header are ignored.
 *
 * Checked: documented statuses only, the message naming the folder; on
 * success the invariants fmio_setup_read promises (at least one shot, one
 * landmark count, finite landmarks, weights in [0, 1], distinct weight names,
 * no image twice), and each shot's image loads or fails with a documented
 * status.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz.h"
#include "io/image.h"
#include "io/setup.h"

#define MAX_FILES 32
#define NAME_MAX_LEN 40
#define MAX_IMAGES 8

static int good_name(const char *s, size_t n)
{
    if (n == 0 || n > NAME_MAX_LEN || s[0] == '.')
        return 0;
    for (size_t i = 0; i < n; i++) {
        char c = s[i];
        if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
              c == '.' || c == '_' || c == '-'))
            return 0;
    }
    return 1;
}

/* Where the header line "=== " at or after pos starts (at pos or after a
 * newline), or size. */
static size_t next_header(const uint8_t *d, size_t size, size_t pos)
{
    for (size_t i = pos; i + 4 <= size; i++)
        if ((i == 0 || d[i - 1] == '\n') && memcmp(d + i, "=== ", 4) == 0)
            return i;
    return size;
}

static void unpack(const uint8_t *d, size_t size)
{
    size_t h = next_header(d, size, 0);
    for (int files = 0; h < size && files < MAX_FILES; files++) {
        size_t name = h + 4, eol = name;
        while (eol < size && d[eol] != '\n')
            eol++;
        size_t body = eol < size ? eol + 1 : size;
        size_t next = next_header(d, size, body);
        size_t end = next;
        if (next < size && end > body && d[end - 1] == '\n')
            end--; /* the newline before the next header belongs to it */
        if (good_name((const char *)d + name, eol - name)) {
            char fname[NAME_MAX_LEN + 1], path[1024];
            memcpy(fname, d + name, eol - name);
            fname[eol - name] = 0;
            fuzz_write(fname, d + body, end - body, path, sizeof path);
        }
        h = next;
    }
}

static void check_setup(const fmio_setup *s)
{
    if (s->n_shots < 1 || s->n_points < 1 || !s->shots || !s->model || !s->model_path ||
        !(s->focal >= 0) || !isfinite(s->focal))
        fuzz_fail("fmio_setup_read: %d shots of %d points, focal %g", s->n_shots, s->n_points,
                  s->focal);
    for (int i = 0; i < s->n_shots; i++) {
        const fmio_shot *sh = &s->shots[i];
        if (!sh->image || !sh->image_path || !sh->pts_path || !sh->landmarks || !sh->lighting)
            fuzz_fail("shot %d: a field is NULL", i);
        for (int k = 0; k < 2 * s->n_points; k++)
            if (!isfinite(sh->landmarks[k]))
                fuzz_fail("shot %d: landmark coordinate %d is not finite", i, k);
        if ((sh->prior == FMIO_PRIOR_WEIGHTS) != (sh->n_weights >= 1))
            fuzz_fail("shot %d: prior %d with %d weights", i, (int)sh->prior, sh->n_weights);
        for (int k = 0; k < sh->n_weights; k++) {
            if (!(sh->weights[k].weight >= 0 && sh->weights[k].weight <= 1))
                fuzz_fail("shot %d: weight %g", i, sh->weights[k].weight);
            for (int j = 0; j < k; j++)
                if (strcmp(sh->weights[j].name, sh->weights[k].name) == 0)
                    fuzz_fail("shot %d: %s twice", i, sh->weights[k].name);
        }
        for (int j = 0; j < i; j++)
            if (strcmp(s->shots[j].image, sh->image) == 0)
                fuzz_fail("image %s listed twice", sh->image);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char err[1024];
    const char *dir = fuzz_dir();
    fuzz_clear();
    unpack(data, size);
    fmio_setup s;
    fm_status st = fmio_setup_read(dir, &s, err, sizeof err);
    fuzz_note("fmio_setup_read: %s %s", fm_status_name(st), st ? err : "");
    if (st != FM_OK) {
        if (st != FM_E_IO && st != FM_E_PARSE && st != FM_E_NOMEM)
            fuzz_fail("fmio_setup_read: %s (%s)", fm_status_name(st), err);
        fuzz_check_err(err, dir);
        if (s.n_shots || s.shots || s.dir || s.model)
            fuzz_fail("fmio_setup_read: the setup is not zeroed after %s", fm_status_name(st));
        return 0;
    }
    check_setup(&s);
    for (int i = 0; i < s.n_shots && i < MAX_IMAGES; i++) {
        fmio_image im;
        st = fmio_setup_load_image(&s, i, i & 1 ? FMIO_RGB : FMIO_GRAY, &im, err, sizeof err);
        if (st != FM_OK && st != FM_E_IO && st != FM_E_PARSE && st != FM_E_UNSUPPORTED &&
            st != FM_E_NOMEM)
            fuzz_fail("fmio_setup_load_image: %s (%s)", fm_status_name(st), err);
        fuzz_note("shot %d image: %s", i, fm_status_name(st));
        if (st == FM_OK && (im.width < 1 || im.height < 1 || im.channels != (i & 1 ? 3 : 1)))
            fuzz_fail("shot %d: image %dx%dx%d", i, im.width, im.height, im.channels);
        fmio_image_free(&im);
    }
    fmio_setup_free(&s);
    return 0;
}
