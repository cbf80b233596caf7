/*
 * import_obj.c - `fmface import obj DIR`: a neutral OBJ plus one OBJ per
 * blendshape holding absolute positions (the Face Cap layout):
 *
 *   <neutral>.obj          mesh: v, vt, f (the one *neutral*.obj, or --neutral)
 *   blendshape_names.txt   optional: the shape names, in model order
 *   <name>.obj             one per shape, absolute positions (v lines at least)
 *   <mtllib>               optional: the neutral's material; map_Kd names a PNG
 *
 * Without blendshape_names.txt every other *.obj with the neutral's vertex
 * count is a shape, in byte order of the file names; OBJs with another count
 * (eyes, teeth) are skipped with a note.
 */
#include "face_import.h"
#include "face_io.h"

#include <dirent.h>
#include <png.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static int cmp_str(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

static void free_list(char **list, int n)
{
    for (int i = 0; i < n; i++)
        free(list[i]);
    free(list);
}

/* The *.obj file names of dir, sorted. */
static fm_status list_objs(const char *dir, char ***out, int *n_out, char *err, size_t err_size)
{
    DIR *d = opendir(dir);
    char **list = NULL;
    int n = 0, cap = 0;
    *out = NULL;
    *n_out = 0;
    if (!d) {
        fmf_errf(err, err_size, "%s: cannot open directory", dir);
        return FM_E_IO;
    }
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
        size_t l = strlen(e->d_name);
        if (l < 5 || strcmp(e->d_name + l - 4, ".obj") != 0)
            continue;
        if (n == cap) {
            int nc = cap ? 2 * cap : 64;
            char **a = realloc(list, (size_t)nc * sizeof *a);
            if (!a)
                goto nomem;
            list = a;
            cap = nc;
        }
        if (!(list[n] = strdup(e->d_name)))
            goto nomem;
        n++;
    }
    closedir(d);
    if (n > 0)
        qsort(list, (size_t)n, sizeof *list, cmp_str);
    *out = list;
    *n_out = n;
    return FM_OK;
nomem:
    closedir(d);
    free_list(list, n);
    fmf_errf(err, err_size, "%s: out of memory", dir);
    return FM_E_NOMEM;
}

/* Load a PNG as 8-bit gray or RGB (alpha dropped, 16-bit reduced). */
static fm_status load_png(const char *path, fmf_face *f, char *err, size_t err_size)
{
    png_image im;
    memset(&im, 0, sizeof im);
    im.version = PNG_IMAGE_VERSION;
    if (!png_image_begin_read_from_file(&im, path)) {
        fmf_errf(err, err_size, "%s: cannot read PNG: %s", path, im.message);
        return FM_E_PARSE;
    }
    int gray = (im.format & PNG_FORMAT_FLAG_COLOR) == 0;
    im.format = gray ? PNG_FORMAT_GRAY : PNG_FORMAT_RGB;
    if (im.width < 1 || im.height < 1 || im.width > FMF_MAX_TEX_SIDE || im.height > FMF_MAX_TEX_SIDE) {
        fmf_errf(err, err_size, "%s: texture %lux%lu out of range [1, %d]", path, (unsigned long)im.width,
                 (unsigned long)im.height, FMF_MAX_TEX_SIDE);
        png_image_free(&im);
        return FM_E_MODEL_LIMIT;
    }
    size_t size = PNG_IMAGE_SIZE(im);
    uint8_t *px = malloc(size);
    if (!px) {
        png_image_free(&im);
        fmf_errf(err, err_size, "%s: out of memory", path);
        return FM_E_NOMEM;
    }
    if (!png_image_finish_read(&im, NULL, px, 0, NULL)) {
        fmf_errf(err, err_size, "%s: cannot decode PNG: %s", path, im.message);
        png_image_free(&im);
        free(px);
        return FM_E_PARSE;
    }
    f->texture = px;
    f->tex_w = (int32_t)im.width;
    f->tex_h = (int32_t)im.height;
    f->tex_channels = gray ? 1 : 3;
    return FM_OK;
}

/* The map_Kd file named in the .mtl at path: the last word of the first
 * map_Kd line (options such as -s come before it). "" when none. */
static fm_status mtl_map_kd(const char *path, char *out, size_t out_size, char *err, size_t err_size)
{
    char *text;
    size_t len;
    out[0] = 0;
    fm_status st = fmf_read_text(path, &text, &len, err, err_size);
    if (st != FM_OK)
        return st;
    long line = 0;
    char *p = text, *ln, *e;
    while ((ln = fmf__next_line(&p, &e)) != NULL) {
        line++;
        if ((size_t)(e - ln) > 7 && strncmp(ln, "map_Kd", 6) == 0 && (ln[6] == ' ' || ln[6] == '\t')) {
            char *w = e;
            while (w > ln && w[-1] != ' ' && w[-1] != '\t')
                w--;
            if ((size_t)(e - w) >= out_size) {
                fmf_errf(err, err_size, "%s:%ld: map_Kd file name too long", path, line);
                free(text);
                return FM_E_PARSE;
            }
            memcpy(out, w, (size_t)(e - w));
            out[e - w] = 0;
            break;
        }
    }
    free(text);
    return FM_OK;
}

/* The texture named by the neutral's material, when there is one. */
static fm_status load_texture(const char *dir, const char *mtllib, const fmf_import_opts *opts, fmf_face *f,
                              char *err, size_t err_size)
{
    char map[256];
    if (!mtllib[0])
        return FM_OK;
    char *mtl = fmf__join(dir, mtllib);
    if (!mtl)
        return FM_E_NOMEM;
    if (access(mtl, F_OK) != 0) {
        fmf__log(opts, "note: %s not found: no texture", mtl);
        free(mtl);
        return FM_OK;
    }
    fm_status st = mtl_map_kd(mtl, map, sizeof map, err, err_size);
    free(mtl);
    if (st != FM_OK || !map[0])
        return st;
    char *png = fmf__join(dir, map);
    if (!png)
        return FM_E_NOMEM;
    if (access(png, F_OK) != 0) {
        fmf__log(opts, "note: texture %s not found: no texture", png);
    } else {
        st = load_png(png, f, err, err_size);
        if (st == FM_OK)
            fmf__log(opts, "%s: texture %ldx%ld", png, (long)f->tex_w, (long)f->tex_h);
    }
    free(png);
    return st;
}

/* A shape name from a file name "name.obj". */
static fm_status stem_name(const char *file, char name[FMF_NAME_MAX], const char *dir, char *err,
                           size_t err_size)
{
    size_t l = strlen(file) - 4;
    if (l == 0 || l >= FMF_NAME_MAX) {
        fmf_errf(err, err_size, "%s/%s: shape name must be 1 to %d bytes", dir, file, FMF_NAME_MAX - 1);
        return FM_E_PARSE;
    }
    memset(name, 0, FMF_NAME_MAX);
    memcpy(name, file, l);
    return FM_OK;
}

fm_status fmf_import_obj(const char *dir, const fmf_import_opts *opts, fmf_face *out, char *err,
                         size_t err_size)
{
    fmf_face f;
    fmf_obj obj;
    char **files = NULL;
    int n_files = 0;
    char *path = NULL, *neutral_path = NULL;
    char mtllib[256];
    float scale = fmf__scale(opts);
    fm_status st;
    fmf_face_init(&f);
    fmf_face_init(out);
    st = list_objs(dir, &files, &n_files, err, err_size);
    if (st != FM_OK)
        return st;
    const char *neutral = opts ? opts->neutral : NULL;
    if (!neutral) {
        for (int i = 0; i < n_files; i++)
            if (strstr(files[i], "neutral")) {
                if (neutral) {
                    fmf_errf(err, err_size, "%s: both %s and %s look like the neutral: give --neutral", dir,
                             neutral, files[i]);
                    st = FM_E_ARG;
                    goto fail;
                }
                neutral = files[i];
            }
        if (!neutral) {
            fmf_errf(err, err_size, "%s: no *neutral*.obj: give --neutral FILE", dir);
            st = FM_E_ARG;
            goto fail;
        }
    }
    if (!(neutral_path = fmf__join(dir, neutral)))
        goto nomem;
    fmf__log(opts, "reading %s", neutral_path);
    st = fmf_obj_read(neutral_path, &obj, err, err_size);
    if (st != FM_OK)
        goto fail;
    memcpy(mtllib, obj.mtllib, sizeof mtllib);
    st = fmf__face_from_obj(&f, &obj, scale, err, err_size);
    if (st != FM_OK)
        goto fail;
    size_t n3 = (size_t)f.n_verts * 3;

    if (!(path = fmf__join(dir, "blendshape_names.txt")))
        goto nomem;
    if (access(path, F_OK) == 0) {
        st = fmf_read_names(path, &f.expr_names, &f.n_expr, err, err_size);
        if (st != FM_OK)
            goto fail;
        if (!(f.expr_basis = malloc((size_t)f.n_expr * n3 * sizeof(float))))
            goto nomem;
        for (int32_t j = 0; j < f.n_expr; j++) {
            char name[FMF_NAME_MAX + 4];
            snprintf(name, sizeof name, "%s.obj", f.expr_names[j]);
            free(path);
            if (!(path = fmf__join(dir, name)))
                goto nomem;
            st = fmf__load_delta(path, f.neutral, f.n_verts, scale, neutral_path,
                                 f.expr_basis + (size_t)j * n3, err, err_size);
            if (st != FM_OK)
                goto fail;
        }
    } else {
        /* Every other OBJ with the neutral's vertex count, by file name. */
        if (!(f.expr_names = calloc((size_t)n_files + 1, FMF_NAME_MAX)) ||
            !(f.expr_basis = malloc(((size_t)n_files + 1) * n3 * sizeof(float))))
            goto nomem;
        for (int i = 0; i < n_files; i++) {
            if (strcmp(files[i], neutral) == 0)
                continue;
            free(path);
            if (!(path = fmf__join(dir, files[i])))
                goto nomem;
            st = fmf_obj_read(path, &obj, err, err_size);
            if (st != FM_OK)
                goto fail;
            int32_t nv = obj.n_v;
            fmf_obj_free(&obj);
            if (nv != f.n_verts) {
                fmf__log(opts, "note: %s: %ld vertices, not %ld: not a blendshape, skipped", path, (long)nv,
                         (long)f.n_verts);
                continue;
            }
            if (f.n_expr == FMF_MAX_MODES) {
                fmf_errf(err, err_size, "%s: more than %d blendshapes", dir, FMF_MAX_MODES);
                st = FM_E_MODEL_LIMIT;
                goto fail;
            }
            st = stem_name(files[i], f.expr_names[f.n_expr], dir, err, err_size);
            if (st == FM_OK)
                st = fmf__load_delta(path, f.neutral, f.n_verts, scale, neutral_path,
                                     f.expr_basis + (size_t)f.n_expr * n3, err, err_size);
            if (st != FM_OK)
                goto fail;
            f.n_expr++;
        }
        if (f.n_expr == 0) {
            free(f.expr_names);
            free(f.expr_basis);
            f.expr_names = NULL;
            f.expr_basis = NULL;
        }
    }
    fmf__log(opts, "%s: %ld blendshapes", dir, (long)f.n_expr);
    st = load_texture(dir, mtllib, opts, &f, err, err_size);
    if (st == FM_E_NOMEM)
        goto nomem;
    if (st != FM_OK)
        goto fail;
    st = fmf__import_finish(&f, opts, NULL, dir, err, err_size);
    if (st != FM_OK)
        goto fail;
    free(path);
    free(neutral_path);
    free_list(files, n_files);
    *out = f;
    return FM_OK;
nomem:
    fmf_errf(err, err_size, "%s: out of memory", dir);
    st = FM_E_NOMEM;
fail:
    free(path);
    free(neutral_path);
    free_list(files, n_files);
    fmf_face_free(&f);
    return st;
}
