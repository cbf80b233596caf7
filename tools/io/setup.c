/* setup.c - setup directories: setup.ini, manifest.tsv, images and .pts. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>

#include "io_internal.h"
#include "outfile.h"
#include "pts.h"
#include "setup.h"

#define TEXT_MAX ((size_t)16 << 20)
#define MANIFEST_MAX_COLS 64

static void free_weights(fmio_shot *shot)
{
    for (int i = 0; i < shot->n_weights; i++)
        free(shot->weights[i].name);
    free(shot->weights);
    shot->weights = NULL;
    shot->n_weights = 0;
}

void fmio_setup_free(fmio_setup *s)
{
    if (!s)
        return;
    for (int i = 0; i < s->n_shots; i++) {
        fmio_shot *sh = &s->shots[i];
        free(sh->image);
        free(sh->image_path);
        free(sh->pts_path);
        free(sh->landmarks);
        free(sh->lighting);
        free_weights(sh);
    }
    free(s->shots);
    free(s->dir);
    free(s->model);
    free(s->model_path);
    memset(s, 0, sizeof *s);
}

static int valid_name_char(char c)
{
    return c != ',' && c != '=' && c != ' ' && c != '\t' && c != '\n' && c != '\r' && c != '\0';
}

fm_status fmio_parse_expression(const char *text, fmio_shot *shot, char *err, size_t err_size)
{
    shot->prior = FMIO_PRIOR_UNKNOWN;
    shot->n_weights = 0;
    shot->weights = NULL;
    char *copy = fmio__strdup(text);
    if (!copy)
        return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    char *t = fmio__trim(copy);
    fm_status st = FM_OK;
    if (strcmp(t, "-") == 0) {
        shot->prior = FMIO_PRIOR_UNKNOWN;
    } else if (strcmp(t, "neutral") == 0) {
        shot->prior = FMIO_PRIOR_NEUTRAL;
    } else if (*t == '\0') {
        st = fmio__err(FM_E_PARSE, err, err_size,
                       "empty expression (write '-' when unknown, or 'neutral')");
    } else {
        int cap = 1;
        for (const char *p = t; *p; p++)
            cap += *p == ',';
        shot->weights = calloc((size_t)cap, sizeof *shot->weights);
        if (!shot->weights) {
            free(copy);
            return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
        }
        shot->prior = FMIO_PRIOR_WEIGHTS;
        char *item = t;
        while (item && st == FM_OK) {
            char *comma = strchr(item, ',');
            if (comma)
                *comma = '\0';
            char *it = fmio__trim(item);
            char *eq = strchr(it, '=');
            if (!eq) {
                st = fmio__err(FM_E_PARSE, err, err_size, "expression item '%s' is not name=weight",
                               it);
                break;
            }
            *eq = '\0';
            char *name = fmio__trim(it);
            float w;
            int ok = *name != '\0';
            for (const char *p = name; *p && ok; p++)
                ok = valid_name_char(*p);
            if (!ok) {
                st = fmio__err(FM_E_PARSE, err, err_size, "bad expression name '%s'", name);
                break;
            }
            if (!fmio_parse_float(eq + 1, &w) || w < 0.0f || w > 1.0f) {
                st = fmio__err(FM_E_PARSE, err, err_size,
                               "weight '%s' of '%s' is not a number in [0, 1]",
                               fmio__trim(eq + 1), name);
                break;
            }
            for (int i = 0; i < shot->n_weights; i++)
                if (strcmp(shot->weights[i].name, name) == 0) {
                    st = fmio__err(FM_E_PARSE, err, err_size, "expression '%s' given twice",
                                   name);
                    break;
                }
            if (st)
                break;
            char *nm = fmio__strdup(name);
            if (!nm) {
                st = fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
                break;
            }
            shot->weights[shot->n_weights].name = nm;
            shot->weights[shot->n_weights].weight = w;
            shot->n_weights++;
            item = comma ? comma + 1 : NULL;
        }
        if (st) {
            free_weights(shot);
            shot->prior = FMIO_PRIOR_UNKNOWN;
        }
    }
    free(copy);
    return st;
}

/* Read DIR/name as text; on success *path (malloc'd) and *buf are the
 * caller's to free. */
static fm_status read_dir_text(const char *dir, const char *name, char **path, uint8_t **buf,
                               char **text, char *err, size_t err_size)
{
    *buf = NULL;
    *path = fmio__join(dir, name);
    if (!*path)
        return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    fm_status st = fmio__read_text(*path, TEXT_MAX, buf, text, err, err_size);
    if (st) {
        free(*path);
        *path = NULL;
    }
    return st;
}

/* --- setup.ini ------------------------------------------------------------ */

static fm_status read_ini(fmio_setup *s, const char *dir, char *err, size_t err_size)
{
    char *path, *text;
    uint8_t *buf;
    fm_status st = read_dir_text(dir, "setup.ini", &path, &buf, &text, err, err_size);
    if (st)
        return st;
    char *cur = text, *line;
    int ln = 0, have_focal = 0;
    while (st == FM_OK && (line = fmio__next_line(&cur)) != NULL) {
        ln++;
        char *t = fmio__trim(line);
        if (*t == '\0' || *t == '#' || *t == ';')
            continue;
        char *eq = strchr(t, '=');
        if (!eq) {
            st = fmio__err(FM_E_PARSE, err, err_size, "%s:%d: expected 'key = value'", path, ln);
            break;
        }
        *eq = '\0';
        char *key = fmio__trim(t), *val = fmio__trim(eq + 1);
        if (strcmp(key, "model") == 0) {
            if (s->model)
                st = fmio__err(FM_E_PARSE, err, err_size, "%s:%d: 'model' given twice", path, ln);
            else if (*val == '\0')
                st = fmio__err(FM_E_PARSE, err, err_size, "%s:%d: empty model path", path, ln);
            else if (!(s->model = fmio__strdup(val)))
                st = fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
        } else if (strcmp(key, "focal") == 0) {
            if (have_focal)
                st = fmio__err(FM_E_PARSE, err, err_size, "%s:%d: 'focal' given twice", path, ln);
            else if (!fmio_parse_double(val, &s->focal) || !(s->focal > 0.0) || s->focal > 1e7)
                st = fmio__err(FM_E_PARSE, err, err_size,
                               "%s:%d: focal '%s' is not a positive number of pixels", path, ln,
                               val);
            have_focal = 1;
        } else if (strcmp(key, "labels") == 0) {
            if (strcmp(val, "hand") && strcmp(val, "automatic"))
                st = fmio__err(FM_E_PARSE, err, err_size,
                               "%s:%d: labels '%s': expected hand or automatic", path, ln, val);
            s->auto_labels = !strcmp(val, "automatic");
        } else {
            st = fmio__err(FM_E_PARSE, err, err_size,
                           "%s:%d: unknown key '%s' (known: model, focal, labels)", path, ln, key);
        }
    }
    if (st == FM_OK && !s->model)
        st = fmio__err(FM_E_PARSE, err, err_size, "%s: no 'model = PATH' line", path);
    if (st == FM_OK && !(s->model_path = fmio__join(dir, s->model)))
        st = fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    free(buf);
    free(path);
    return st;
}

/* --- manifest.tsv ----------------------------------------------------------- */

/* Split line at tabs in place into at most cap fields; returns the count. */
static int split_tabs(char *line, char **fields, int cap)
{
    int n = 0;
    char *p = line;
    for (;;) {
        char *tab = strchr(p, '\t');
        if (n < cap)
            fields[n] = p;
        n++;
        if (!tab)
            break;
        *tab = '\0';
        p = tab + 1;
    }
    return n;
}

/* "dir/stem.pts" for image "stem.ext" (the last extension of the base name). */
static char *pts_path_for(const char *dir, const char *image)
{
    size_t n = strlen(image);
    const char *slash = strrchr(image, '/');
    const char *dot = strrchr(image, '.');
    if (dot && (!slash || dot > slash + 1) && dot != image)
        n = (size_t)(dot - image);
    char *rel = malloc(n + 5);
    if (!rel)
        return NULL;
    memcpy(rel, image, n);
    memcpy(rel + n, ".pts", 5);
    char *full = fmio__join(dir, rel);
    free(rel);
    return full;
}

static int is_file(const char *path)
{
    struct stat sb;
    errno = 0;
    return stat(path, &sb) == 0 && S_ISREG(sb.st_mode);
}

static fm_status read_row(fmio_setup *s, fmio_shot *sh, const char *dir, const char *mpath,
                          int ln, char **f, const int col[3], unsigned flags, char *err,
                          size_t err_size)
{
    char msg[512];
    char *image = fmio__trim(f[col[0]]);
    if (*image == '\0')
        return fmio__err(FM_E_PARSE, err, err_size, "%s:%d: empty image name", mpath, ln);
    for (int i = 0; i < s->n_shots; i++)
        if (strcmp(s->shots[i].image, image) == 0)
            return fmio__err(FM_E_PARSE, err, err_size, "%s:%d: image '%s' is listed twice",
                             mpath, ln, image);
    if (!(sh->image = fmio__strdup(image)) || !(sh->image_path = fmio__join(dir, image)) ||
        !(sh->pts_path = pts_path_for(dir, image)) ||
        !(sh->lighting = fmio__strdup(fmio__trim(f[col[2]]))))
        return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    for (int i = 0; i < s->n_shots; i++)
        if (strcmp(s->shots[i].pts_path, sh->pts_path) == 0)
            return fmio__err(FM_E_PARSE, err, err_size,
                             "%s:%d: images '%s' and '%s' would share the landmark file %s",
                             mpath, ln, s->shots[i].image, image, sh->pts_path);
    if (fmio_parse_expression(f[col[1]], sh, msg, sizeof msg) != FM_OK)
        return fmio__err(FM_E_PARSE, err, err_size, "%s:%d: %s", mpath, ln, msg);
    if (!is_file(sh->image_path))
        return fmio__err(FM_E_IO, err, err_size, "%s:%d: image %s: %s", mpath, ln,
                         sh->image_path, errno ? strerror(errno) : "not a regular file");
    if (flags & FMIO_SETUP_NO_LANDMARKS)
        return FM_OK; /* fmsetup label writes them */
    if (!is_file(sh->pts_path))
        return fmio__err(FM_E_IO, err, err_size, "%s:%d: landmarks %s for image '%s': %s", mpath,
                         ln, sh->pts_path, image, errno ? strerror(errno) : "not a regular file");
    int n;
    /* Any count, compared here: a bad file's own error is the only message
     * (not followed by an unrelated one about the count). */
    fm_status st = fmio_pts_read(sh->pts_path, 0, &sh->landmarks, &n, msg, sizeof msg);
    if (st)
        return fmio__err(st, err, err_size, "%s (shot '%s', %s:%d)", msg, image, mpath, ln);
    if (s->n_points > 0 && n != s->n_points) /* n_points is line 2 of a .pts */
        return fmio__err(FM_E_PARSE, err, err_size,
                         "%s:2: n_points is %d, expected %d as in the shots before (shot '%s', "
                         "%s:%d); every shot needs the same landmark count",
                         sh->pts_path, n, s->n_points, image, mpath, ln);
    s->n_points = n;
    return FM_OK;
}

static fm_status read_manifest(fmio_setup *s, const char *dir, unsigned flags, char *err,
                               size_t err_size)
{
    char *path, *text;
    uint8_t *buf;
    fm_status st = read_dir_text(dir, "manifest.tsv", &path, &buf, &text, err, err_size);
    if (st)
        return st;
    int rows = 0;
    for (const char *p = text; *p; p++)
        rows += *p == '\n';
    s->shots = calloc((size_t)rows + 1, sizeof *s->shots);
    if (!s->shots) {
        free(buf);
        free(path);
        return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    }
    static const char *const need[3] = {"image", "expression", "lighting"};
    int col[3] = {-1, -1, -1}, n_cols = 0, ln = 0;
    char *fields[MANIFEST_MAX_COLS];
    char *cur = text, *line;
    while (st == FM_OK && (line = fmio__next_line(&cur)) != NULL) {
        ln++;
        const char *t = line; /* not trimmed in place: a trailing tab is an empty field */
        while (*t == ' ' || *t == '\t')
            t++;
        if (*t == '\0' || *t == '#')
            continue;
        int n = split_tabs(line, fields, MANIFEST_MAX_COLS);
        if (n > MANIFEST_MAX_COLS) {
            st = fmio__err(FM_E_PARSE, err, err_size, "%s:%d: more than %d columns", path, ln,
                           MANIFEST_MAX_COLS);
            break;
        }
        if (n_cols == 0) { /* the header */
            n_cols = n;
            for (int i = 0; i < n && st == FM_OK; i++) {
                char *name = fmio__trim(fields[i]);
                for (int j = 0; j < i; j++)
                    if (strcmp(name, fields[j]) == 0)
                        st = fmio__err(FM_E_PARSE, err, err_size,
                                       "%s:%d: column '%s' appears twice", path, ln, name);
                fields[i] = name;
                for (int k = 0; k < 3; k++)
                    if (strcmp(name, need[k]) == 0)
                        col[k] = i;
            }
            for (int k = 0; k < 3 && st == FM_OK; k++)
                if (col[k] < 0)
                    st = fmio__err(FM_E_PARSE, err, err_size,
                                   "%s:%d: header has no '%s' column (needs image, expression, "
                                   "lighting, tab-separated)",
                                   path, ln, need[k]);
            continue;
        }
        if (n != n_cols) {
            st = fmio__err(FM_E_PARSE, err, err_size,
                           "%s:%d: %d tab-separated fields, the header has %d", path, ln, n,
                           n_cols);
            break;
        }
        fmio_shot *sh = &s->shots[s->n_shots];
        st = read_row(s, sh, dir, path, ln, fields, col, flags, err, err_size);
        s->n_shots++; /* counted even on error, so fmio_setup_free frees it */
    }
    if (st == FM_OK && n_cols == 0)
        st = fmio__err(FM_E_PARSE, err, err_size, "%s: empty manifest (no header line)", path);
    if (st == FM_OK && s->n_shots == 0)
        st = fmio__err(FM_E_PARSE, err, err_size, "%s: no shots listed", path);
    free(buf);
    free(path);
    return st;
}

fm_status fmio_setup_read(const char *dir, fmio_setup *out, char *err, size_t err_size)
{
    return fmio_setup_read_flags(dir, 0, out, err, err_size);
}

fm_status fmio_setup_read_flags(const char *dir, unsigned flags, fmio_setup *out, char *err,
                                size_t err_size)
{
    memset(out, 0, sizeof *out);
    if (!dir || !*dir)
        return fmio__err(FM_E_ARG, err, err_size, "no setup directory given");
    struct stat sb;
    if (stat(dir, &sb) != 0)
        return fmio__err(FM_E_IO, err, err_size, "%s: %s", dir, strerror(errno));
    if (!S_ISDIR(sb.st_mode))
        return fmio__err(FM_E_IO, err, err_size, "%s: not a directory", dir);
    if (!(out->dir = fmio__strdup(dir)))
        return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    fm_status st = read_ini(out, dir, err, err_size);
    if (st == FM_OK)
        st = read_manifest(out, dir, flags, err, err_size);
    if (st)
        fmio_setup_free(out);
    return st;
}

fm_status fmio_setup_load_image(const fmio_setup *s, int i, int want_channels, fmio_image *out,
                                char *err, size_t err_size)
{
    if (!s || i < 0 || i >= s->n_shots)
        return fmio__err(FM_E_ARG, err, err_size, "shot index %d out of range", i);
    return fmio_image_load(s->shots[i].image_path, want_channels, out, err, err_size);
}

/* --- writing ---------------------------------------------------------------- */

static int clean_field(const char *s)
{
    for (; s && *s; s++)
        if (*s == '\t' || *s == '\n' || *s == '\r')
            return 0;
    return 1;
}

fm_status fmio_setup_write_ini(const char *dir, const fmio_setup *s, char *err, size_t err_size)
{
    if (!dir || !s || !s->model || !*s->model || strchr(s->model, '\n'))
        return fmio__err(FM_E_ARG, err, err_size, "%s: bad setup (model)", dir ? dir : "(null)");
    /* through a temporary (outfile.h) */
    char *path = fmio__join(dir, "setup.ini");
    if (!path)
        return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    fmio_out *o;
    fm_status st = fmio_out_open(path, 0, &o, err, err_size);
    free(path);
    if (st)
        return st;
    FILE *f = fmio_out_file(o);
    fprintf(f, "# libfm setup directory (docs/setup-directory.md)\nmodel = %s\n", s->model);
    if (s->focal > 0)
        fprintf(f, "focal = %.9g\n", s->focal);
    if (s->auto_labels)
        fprintf(f, "labels = automatic\n");
    return fmio_out_commit(o, err, err_size);
}

static fm_status write_files(const char *dir, const fmio_setup *s, char *err, size_t err_size)
{
    /* setup.ini and manifest.tsv each through a temporary (outfile.h). */
    fm_status st = fmio_setup_write_ini(dir, s, err, err_size);
    if (st)
        return st;
    fmio_out *o;
    FILE *f;
    char *path = fmio__join(dir, "manifest.tsv");
    if (!path)
        return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    st = fmio_out_open(path, 0, &o, err, err_size);
    free(path);
    if (st)
        return st;
    f = fmio_out_file(o);
    fprintf(f, "image\texpression\tlighting\n");
    for (int i = 0; i < s->n_shots; i++) {
        const fmio_shot *sh = &s->shots[i];
        fprintf(f, "%s\t", sh->image);
        if (sh->prior == FMIO_PRIOR_NEUTRAL)
            fputs("neutral", f);
        else if (sh->prior == FMIO_PRIOR_WEIGHTS)
            for (int k = 0; k < sh->n_weights; k++)
                fprintf(f, "%s%s=%.9g", k ? "," : "", sh->weights[k].name,
                        (double)sh->weights[k].weight);
        else
            fputs("-", f);
        fprintf(f, "\t%s\n", sh->lighting ? sh->lighting : "");
    }
    st = fmio_out_commit(o, err, err_size);
    for (int i = 0; i < s->n_shots && st == FM_OK && s->n_points > 0; i++) {
        char *pp = pts_path_for(dir, s->shots[i].image);
        if (!pp)
            return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
        st = fmio_pts_write(pp, s->shots[i].landmarks, s->n_points, err, err_size);
        free(pp);
    }
    return st;
}

fm_status fmio_setup_write(const char *dir, const fmio_setup *s, char *err, size_t err_size)
{
    if (!dir || !s || !s->model || !*s->model || !clean_field(s->model) ||
        strchr(s->model, '\n') || s->n_shots < 1 || s->n_points < 0 || !s->shots)
        return fmio__err(FM_E_ARG, err, err_size, "%s: bad setup (model, shots or points)",
                         dir ? dir : "(null)");
    for (int i = 0; i < s->n_shots; i++) {
        const fmio_shot *sh = &s->shots[i];
        if (!sh->image || !*sh->image || !clean_field(sh->image) || !clean_field(sh->lighting) ||
            (s->n_points > 0 && !sh->landmarks))
            return fmio__err(FM_E_ARG, err, err_size, "%s: shot %d: bad image name, lighting "
                             "tag or landmarks", dir, i);
        if (sh->prior == FMIO_PRIOR_WEIGHTS && sh->n_weights < 1)
            return fmio__err(FM_E_ARG, err, err_size, "%s: shot %d: no weights", dir, i);
        for (int k = 0; sh->prior == FMIO_PRIOR_WEIGHTS && k < sh->n_weights; k++) {
            const char *nm = sh->weights[k].name;
            int ok = nm && *nm && sh->weights[k].weight >= 0.0f && sh->weights[k].weight <= 1.0f;
            for (const char *p = nm; ok && *p; p++)
                ok = valid_name_char(*p);
            if (!ok)
                return fmio__err(FM_E_ARG, err, err_size,
                                 "%s: shot %d: bad expression name or weight", dir, i);
        }
        char *pi = pts_path_for(NULL, sh->image);
        if (!pi)
            return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
        for (int j = 0; j < i; j++) {
            char *pj = pts_path_for(NULL, s->shots[j].image);
            int same = !pj || strcmp(pi, pj) == 0;
            free(pj);
            if (same) {
                free(pi);
                return fmio__err(FM_E_ARG, err, err_size,
                                 "%s: images '%s' and '%s' are the same or share a .pts name",
                                 dir, s->shots[j].image, sh->image);
            }
        }
        free(pi);
    }
    if (mkdir(dir, 0777) != 0 && errno != EEXIST)
        return fmio__err(FM_E_IO, err, err_size, "%s: cannot create directory: %s", dir,
                         strerror(errno));
    return write_files(dir, s, err, err_size);
}
