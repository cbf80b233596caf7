/*
 * fmf_io.c - the face-model file (.fmf): write, read and validate.
 *
 * The byte layout is specified in docs/face-model-format.md. In short: a
 * 24-byte header (magic, version, reserved flags, file size), a sequence of
 * chunks (4-byte tag, u64 length, payload), and a CRC-32 of everything before
 * it in the last 4 bytes. All values are little-endian and are encoded and
 * decoded byte by byte, so the file is the same on every host.
 *
 * The reader makes two passes: the first checks the size and the checksum,
 * the second decodes the chunks, checking every count against the chunk
 * length; the decoded model is then validated as a whole (fmf_face_check),
 * the same check the writer applies before writing.
 */
#include "face_io.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "runtime/format/byteorder.h"
#include "runtime/format/model_format.h" /* fm__crc32, the CRC-32 of model.bin too */

static const uint8_t fmf_magic[8] = {0x89, 'F', 'M', 'F', 0x0D, 0x0A, 0x1A, 0x0A};

#define HEADER_SIZE 24u
#define CHUNK_HEAD 12u
#define LM_SIZE 28u
#define LM_FLAG_SILHOUETTE 1u
#define FMF_FLAG_IBUG68 1u /* header flags bit 0: the landmarks are iBUG 68 (fmf_face.ibug68) */

void fmf_errf(char *err, size_t err_size, const char *fmt, ...)
{
    va_list ap;
    if (!err || err_size == 0)
        return;
    va_start(ap, fmt);
    vsnprintf(err, err_size, fmt, ap);
    va_end(ap);
}

/* ---- validation ----------------------------------------------------------- */

static int all_finite(const float *a, size_t n, size_t *bad)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(a[i])) {
            *bad = i;
            return 0;
        }
    return 1;
}

#define CHECK_FINITE(arr, n, label)                                                            \
    do {                                                                                       \
        size_t bad_;                                                                           \
        if ((arr) && !all_finite((arr), (n), &bad_)) {                                         \
            fmf_errf(err, err_size, "%s: %s: value %zu is not finite", what, (label), bad_);   \
            return FM_E_MODEL_CORRUPT;                                                         \
        }                                                                                      \
    } while (0)

static fm_status check_name(const char *name, int j, const char *what, char *err, size_t err_size)
{
    size_t len = 0;
    while (len < FMF_NAME_MAX && name[len])
        len++;
    if (len == 0 || len == FMF_NAME_MAX) {
        fmf_errf(err, err_size, "%s: expression %d: name is empty or longer than %d bytes", what, j,
                 FMF_NAME_MAX - 1);
        return FM_E_MODEL_CORRUPT;
    }
    for (size_t i = 0; i < len; i++) {
        unsigned char c = (unsigned char)name[i];
        if (c <= 0x20 || c >= 0x7F) {
            fmf_errf(err, err_size, "%s: expression %d: name has a space or a non-printable byte", what,
                     j);
            return FM_E_MODEL_CORRUPT;
        }
    }
    return FM_OK;
}

fm_status fmf_face_check(const fmf_face *face, const char *what, char *err, size_t err_size)
{
    if (!what)
        what = "face model";
    if (!face) {
        fmf_errf(err, err_size, "%s: no model", what);
        return FM_E_ARG;
    }
    int32_t nv = face->n_verts;
    if (nv < 1 || nv > FMF_MAX_VERTS || !face->neutral) {
        fmf_errf(err, err_size, "%s: vertex count %ld out of range [1, %d] or no vertices", what,
                 (long)nv, FMF_MAX_VERTS);
        return nv > FMF_MAX_VERTS ? FM_E_MODEL_LIMIT : FM_E_MODEL_CORRUPT;
    }
    size_t n3 = (size_t)nv * 3;
    CHECK_FINITE(face->neutral, n3, "neutral");
    if (face->n_id < 0 || face->n_id > FMF_MAX_MODES || (face->n_id > 0 && (!face->id_basis || !face->id_sigma))) {
        fmf_errf(err, err_size, "%s: identity mode count %ld out of range or arrays missing", what,
                 (long)face->n_id);
        return FM_E_MODEL_CORRUPT;
    }
    if (face->n_id > 0) {
        CHECK_FINITE(face->id_basis, (size_t)face->n_id * n3, "identity basis");
        CHECK_FINITE(face->id_sigma, (size_t)face->n_id, "identity sigma");
        for (int32_t i = 0; i < face->n_id; i++)
            if (!(face->id_sigma[i] > 0.0f)) {
                fmf_errf(err, err_size, "%s: identity mode %ld: sigma must be > 0", what, (long)i);
                return FM_E_MODEL_CORRUPT;
            }
    }
    if (face->n_expr < 0 || face->n_expr > FMF_MAX_MODES ||
        (face->n_expr > 0 && (!face->expr_basis || !face->expr_names))) {
        fmf_errf(err, err_size, "%s: expression count %ld out of range or arrays missing", what,
                 (long)face->n_expr);
        return FM_E_MODEL_CORRUPT;
    }
    if (face->n_expr > 0) {
        CHECK_FINITE(face->expr_basis, (size_t)face->n_expr * n3, "expression basis");
        for (int32_t j = 0; j < face->n_expr; j++) {
            fm_status st = check_name(face->expr_names[j], (int)j, what, err, err_size);
            if (st != FM_OK)
                return st;
            for (int32_t k = 0; k < j; k++)
                if (strcmp(face->expr_names[j], face->expr_names[k]) == 0) {
                    fmf_errf(err, err_size, "%s: expression name '%s' appears twice", what,
                             face->expr_names[j]);
                    return FM_E_MODEL_CORRUPT;
                }
        }
    }
    if (face->core_n_id < 0 || face->core_n_id > FMF_MAX_MODES || face->core_n_expr < 0 ||
        face->core_n_expr > FMF_MAX_MODES || ((face->core_n_id == 0) != (face->core_n_expr == 0)) ||
        (face->core_n_id > 0 && (!face->core || !face->core_u_exp))) {
        fmf_errf(err, err_size, "%s: core tensor dimensions %ld x %ld out of range or arrays missing",
                 what, (long)face->core_n_id, (long)face->core_n_expr);
        return FM_E_MODEL_CORRUPT;
    }
    if (face->core_n_id > 0) {
        CHECK_FINITE(face->core, n3 * (size_t)face->core_n_id * (size_t)face->core_n_expr, "core tensor");
        CHECK_FINITE(face->core_u_exp, (size_t)face->core_n_expr * (size_t)face->n_expr, "core U_exp");
    }
    if (face->n_landmarks < 0 || face->n_landmarks > FMF_MAX_LANDMARKS ||
        (face->n_landmarks > 0 && !face->landmarks)) {
        fmf_errf(err, err_size, "%s: landmark count %ld out of range", what, (long)face->n_landmarks);
        return FM_E_MODEL_CORRUPT;
    }
    for (int32_t k = 0; k < face->n_landmarks; k++) {
        const fmf_landmark *lm = &face->landmarks[k];
        float sum = 0.0f;
        for (int t = 0; t < 3; t++) {
            if (lm->v[t] < 0 || lm->v[t] >= nv) {
                fmf_errf(err, err_size, "%s: landmark %ld: vertex index %ld out of range [0, %ld)", what,
                         (long)k, (long)lm->v[t], (long)nv);
                return FM_E_MODEL_CORRUPT;
            }
            if (!isfinite(lm->w[t])) {
                fmf_errf(err, err_size, "%s: landmark %ld: weight %d is not finite", what, (long)k, t);
                return FM_E_MODEL_CORRUPT;
            }
            sum += lm->w[t];
        }
        if (fabsf(sum - 1.0f) > FMF_BARY_SUM_TOL) {
            fmf_errf(err, err_size, "%s: landmark %ld: barycentric weights sum to %g, not 1", what,
                     (long)k, (double)sum);
            return FM_E_MODEL_CORRUPT;
        }
        if (lm->silhouette > 1) {
            fmf_errf(err, err_size, "%s: landmark %ld: silhouette flag must be 0 or 1", what, (long)k);
            return FM_E_MODEL_CORRUPT;
        }
    }
    if (face->n_tris < 0 || face->n_tris > FMF_MAX_TRIS || (face->n_tris > 0 && !face->tris) ||
        (face->n_tris == 0 && face->tri_uv)) {
        fmf_errf(err, err_size, "%s: triangle count %ld out of range, or UVs without triangles", what,
                 (long)face->n_tris);
        return FM_E_MODEL_CORRUPT;
    }
    for (size_t i = 0; i < (size_t)face->n_tris * 3; i++)
        if (face->tris[i] < 0 || face->tris[i] >= nv) {
            fmf_errf(err, err_size, "%s: triangle %zu: vertex index %ld out of range [0, %ld)", what, i / 3,
                     (long)face->tris[i], (long)nv);
            return FM_E_MODEL_CORRUPT;
        }
    if (face->n_tris > 0)
        CHECK_FINITE(face->tri_uv, (size_t)face->n_tris * 6, "triangle UVs");
    if (face->texture || face->tex_w || face->tex_h || face->tex_channels) {
        if (!face->texture || face->tex_w < 1 || face->tex_h < 1 || face->tex_w > FMF_MAX_TEX_SIDE ||
            face->tex_h > FMF_MAX_TEX_SIDE || (face->tex_channels != 1 && face->tex_channels != 3)) {
            fmf_errf(err, err_size, "%s: texture %ldx%ld with %ld channels is invalid", what,
                     (long)face->tex_w, (long)face->tex_h, (long)face->tex_channels);
            return FM_E_MODEL_CORRUPT;
        }
    }
    return FM_OK;
}

/* ---- writer --------------------------------------------------------------- */

typedef struct writer {
    FILE *f;
    uint32_t crc;
    uint64_t n; /* bytes written so far */
    int failed;
    size_t len;
    uint8_t buf[1 << 16];
} writer;

static void wr_flush(writer *w)
{
    if (w->len == 0)
        return;
    w->crc = fm__crc32(w->crc, w->buf, w->len);
    if (!w->failed && fwrite(w->buf, 1, w->len, w->f) != w->len)
        w->failed = 1;
    w->n += w->len;
    w->len = 0;
}

static uint8_t *wr_space(writer *w, size_t k)
{
    if (w->len + k > sizeof w->buf)
        wr_flush(w);
    uint8_t *p = w->buf + w->len;
    w->len += k;
    return p;
}

static void wr_u32(writer *w, uint32_t v) { fm__put_le32(wr_space(w, 4), v); }
static void wr_f32s(writer *w, const float *a, size_t n)
{
    for (size_t i = 0; i < n; i++)
        fm__put_le32(wr_space(w, 4), fm__f32_bits(a[i]));
}
static void wr_bytes(writer *w, const void *data, size_t n)
{
    const uint8_t *p = data;
    while (n > 0) {
        size_t k = n < 4096 ? n : 4096;
        memcpy(wr_space(w, k), p, k);
        p += k;
        n -= k;
    }
}
static void wr_chunk(writer *w, const char tag[4], uint64_t len)
{
    uint8_t *p = wr_space(w, CHUNK_HEAD);
    memcpy(p, tag, 4);
    fm__put_le64(p + 4, len);
}

/* Payload sizes of each chunk, shared by the writer and the reader. */
static uint64_t len_vert(uint64_t nv) { return 4 + 12 * nv; }
static uint64_t len_iden(uint64_t n, uint64_t nv) { return 4 + 4 * n + 12 * n * nv; }
static uint64_t len_expr(uint64_t n, uint64_t nv) { return 4 + (uint64_t)FMF_NAME_MAX * n + 12 * n * nv; }
static uint64_t len_core(uint64_t ci, uint64_t ce, uint64_t ne, uint64_t nv)
{
    return 12 + 4 * (3 * nv * ci * ce + ce * ne);
}
static uint64_t len_lmks(uint64_t n) { return 4 + LM_SIZE * n; }
static uint64_t len_tris(uint64_t n) { return 4 + 12 * n; }
static uint64_t len_tuvs(uint64_t n) { return 4 + 24 * n; }
static uint64_t len_vrgb(uint64_t nv) { return 4 + 3 * nv; }
static uint64_t len_texr(uint64_t w, uint64_t h, uint64_t c) { return 12 + w * h * c; }

static uint64_t file_size_of(const fmf_face *face)
{
    uint64_t nv = (uint64_t)face->n_verts, s = HEADER_SIZE + 4;
    s += CHUNK_HEAD + len_vert(nv);
    if (face->n_id > 0)
        s += CHUNK_HEAD + len_iden((uint64_t)face->n_id, nv);
    if (face->n_expr > 0)
        s += CHUNK_HEAD + len_expr((uint64_t)face->n_expr, nv);
    if (face->core_n_id > 0)
        s += CHUNK_HEAD + len_core((uint64_t)face->core_n_id, (uint64_t)face->core_n_expr,
                                   (uint64_t)face->n_expr, nv);
    if (face->n_landmarks > 0)
        s += CHUNK_HEAD + len_lmks((uint64_t)face->n_landmarks);
    if (face->n_tris > 0)
        s += CHUNK_HEAD + len_tris((uint64_t)face->n_tris);
    if (face->tri_uv)
        s += CHUNK_HEAD + len_tuvs((uint64_t)face->n_tris);
    if (face->vert_rgb)
        s += CHUNK_HEAD + len_vrgb(nv);
    if (face->texture)
        s += CHUNK_HEAD + len_texr((uint64_t)face->tex_w, (uint64_t)face->tex_h,
                                   (uint64_t)face->tex_channels);
    return s;
}

static void write_body(writer *w, const fmf_face *face, uint64_t total)
{
    uint64_t nv = (uint64_t)face->n_verts;
    size_t n3 = (size_t)nv * 3;
    uint8_t *h = wr_space(w, HEADER_SIZE);
    memcpy(h, fmf_magic, 8);
    fm__put_le16(h + 8, FMF_VERSION_MAJOR);
    fm__put_le16(h + 10, FMF_VERSION_MINOR);
    /* the layout flag describes 68 landmarks: a face that lost them loses it */
    fm__put_le32(h + 12, face->ibug68 && face->n_landmarks == 68 ? FMF_FLAG_IBUG68 : 0u);
    fm__put_le64(h + 16, total);

    wr_chunk(w, "VERT", len_vert(nv));
    wr_u32(w, (uint32_t)nv);
    wr_f32s(w, face->neutral, n3);
    if (face->n_id > 0) {
        wr_chunk(w, "IDEN", len_iden((uint64_t)face->n_id, nv));
        wr_u32(w, (uint32_t)face->n_id);
        wr_f32s(w, face->id_sigma, (size_t)face->n_id);
        wr_f32s(w, face->id_basis, (size_t)face->n_id * n3);
    }
    if (face->n_expr > 0) {
        wr_chunk(w, "EXPR", len_expr((uint64_t)face->n_expr, nv));
        wr_u32(w, (uint32_t)face->n_expr);
        for (int32_t j = 0; j < face->n_expr; j++) {
            uint8_t name[FMF_NAME_MAX];
            memset(name, 0, sizeof name);
            memcpy(name, face->expr_names[j], strlen(face->expr_names[j])); /* checked < 32 */
            wr_bytes(w, name, sizeof name);
        }
        wr_f32s(w, face->expr_basis, (size_t)face->n_expr * n3);
    }
    if (face->core_n_id > 0) {
        wr_chunk(w, "CORE", len_core((uint64_t)face->core_n_id, (uint64_t)face->core_n_expr,
                                     (uint64_t)face->n_expr, nv));
        wr_u32(w, (uint32_t)face->core_n_id);
        wr_u32(w, (uint32_t)face->core_n_expr);
        wr_u32(w, (uint32_t)face->n_expr);
        wr_f32s(w, face->core, n3 * (size_t)face->core_n_id * (size_t)face->core_n_expr);
        wr_f32s(w, face->core_u_exp, (size_t)face->core_n_expr * (size_t)face->n_expr);
    }
    if (face->n_landmarks > 0) {
        wr_chunk(w, "LMKS", len_lmks((uint64_t)face->n_landmarks));
        wr_u32(w, (uint32_t)face->n_landmarks);
        for (int32_t k = 0; k < face->n_landmarks; k++) {
            const fmf_landmark *lm = &face->landmarks[k];
            for (int t = 0; t < 3; t++)
                wr_u32(w, (uint32_t)lm->v[t]);
            wr_f32s(w, lm->w, 3);
            wr_u32(w, lm->silhouette ? LM_FLAG_SILHOUETTE : 0u);
        }
    }
    if (face->n_tris > 0) {
        wr_chunk(w, "TRIS", len_tris((uint64_t)face->n_tris));
        wr_u32(w, (uint32_t)face->n_tris);
        for (size_t i = 0; i < (size_t)face->n_tris * 3; i++)
            wr_u32(w, (uint32_t)face->tris[i]);
    }
    if (face->tri_uv) {
        wr_chunk(w, "TUVS", len_tuvs((uint64_t)face->n_tris));
        wr_u32(w, (uint32_t)face->n_tris);
        wr_f32s(w, face->tri_uv, (size_t)face->n_tris * 6);
    }
    if (face->vert_rgb) {
        wr_chunk(w, "VRGB", len_vrgb(nv));
        wr_u32(w, (uint32_t)nv);
        wr_bytes(w, face->vert_rgb, n3);
    }
    if (face->texture) {
        wr_chunk(w, "TEXR", len_texr((uint64_t)face->tex_w, (uint64_t)face->tex_h,
                                     (uint64_t)face->tex_channels));
        wr_u32(w, (uint32_t)face->tex_w);
        wr_u32(w, (uint32_t)face->tex_h);
        wr_u32(w, (uint32_t)face->tex_channels);
        wr_bytes(w, face->texture, (size_t)face->tex_w * (size_t)face->tex_h * (size_t)face->tex_channels);
    }
    wr_flush(w);
    uint8_t c[4];
    fm__put_le32(c, w->crc);
    if (!w->failed && fwrite(c, 1, 4, w->f) != 4)
        w->failed = 1;
    w->n += 4;
}

/* The body to an open stream; 1 on success. */
static int write_to(const fmf_face *face, FILE *f)
{
    writer *w = malloc(sizeof *w);
    if (!w)
        return 0;
    memset(w, 0, offsetof(writer, buf));
    w->f = f;
    uint64_t total = file_size_of(face);
    write_body(w, face, total);
    int ok = !w->failed && w->n == total;
    free(w);
    return ok;
}

fm_status fmf_face_write_stream(const fmf_face *face, FILE *f, const char *name, char *err,
                                size_t err_size)
{
    if (!f || !name) {
        fmf_errf(err, err_size, "fmf_face_write_stream: no stream or name");
        return FM_E_ARG;
    }
    fm_status st = fmf_face_check(face, name, err, err_size);
    if (st != FM_OK)
        return st;
    if (!write_to(face, f) || fflush(f) != 0) {
        fmf_errf(err, err_size, "%s: write failed: %s", name, strerror(errno));
        return FM_E_IO;
    }
    return FM_OK;
}

fm_status fmf_face_write(const fmf_face *face, const char *path, char *err, size_t err_size)
{
    if (!path) {
        fmf_errf(err, err_size, "fmf_face_write: no path");
        return FM_E_ARG;
    }
    fm_status st = fmf_face_check(face, path, err, err_size);
    if (st != FM_OK)
        return st;
    /* Write next to the target and rename, so a failed write never leaves a
     * half file in place of a good one. (The tools write through
     * tools/io/outfile.h and fmf_face_write_stream instead, which also
     * refuses devices and uses a unique temporary.) */
    size_t plen = strlen(path);
    char *tmp = malloc(plen + 8);
    if (!tmp) {
        fmf_errf(err, err_size, "%s: out of memory", path);
        return FM_E_NOMEM;
    }
    memcpy(tmp, path, plen);
    memcpy(tmp + plen, ".tmp", 5);
    FILE *f = fopen(tmp, "wb");
    if (!f) {
        fmf_errf(err, err_size, "%s: cannot create: %s", tmp, strerror(errno));
        free(tmp);
        return FM_E_IO;
    }
    int bad = !write_to(face, f);
    if (fclose(f) != 0)
        bad = 1;
    if (!bad && rename(tmp, path) != 0)
        bad = 2;
    if (bad) {
        fmf_errf(err, err_size, "%s: write failed: %s", bad == 2 ? path : tmp, strerror(errno));
        remove(tmp);
    }
    free(tmp);
    return bad ? FM_E_IO : FM_OK;
}

/* ---- reader --------------------------------------------------------------- */

typedef struct reader {
    FILE *f;
    const char *path;
    uint64_t pos, end; /* end: where the chunks stop (file size - 4) */
    uint32_t core_cols; /* U_exp columns of the CORE chunk, checked against EXPR */
    char *err;
    size_t err_size;
    uint8_t buf[1 << 16];
} reader;

/* Read exactly n bytes of the chunk area. */
static fm_status rd_bytes(reader *r, void *dst, size_t n)
{
    if ((uint64_t)n > r->end - r->pos) {
        fmf_errf(r->err, r->err_size, "%s: chunk data runs past the end of the file", r->path);
        return FM_E_MODEL_CORRUPT;
    }
    if (fread(dst, 1, n, r->f) != n) {
        fmf_errf(r->err, r->err_size, "%s: read error", r->path);
        return FM_E_IO;
    }
    r->pos += n;
    return FM_OK;
}

/* Read n little-endian 32-bit words into dst: uint32_t values, or float
 * values (their IEEE-754 bits) when as_float. */
static fm_status rd_words(reader *r, void *dst, size_t n, int as_float)
{
    uint32_t *du = dst;
    float *df = dst;
    while (n > 0) {
        size_t k = n < sizeof r->buf / 4 ? n : sizeof r->buf / 4;
        fm_status st = rd_bytes(r, r->buf, k * 4);
        if (st != FM_OK)
            return st;
        for (size_t i = 0; i < k; i++) {
            uint32_t u = fm__get_le32(r->buf + 4 * i);
            if (as_float)
                *df++ = fm__bits_f32(u);
            else
                *du++ = u;
        }
        n -= k;
    }
    return FM_OK;
}

static fm_status rd_f32s(reader *r, float *dst, size_t n) { return rd_words(r, dst, n, 1); }

static fm_status rd_u32(reader *r, uint32_t *v)
{
    uint8_t b[4];
    fm_status st = rd_bytes(r, b, 4);
    *v = fm__get_le32(b);
    return st;
}

static void *alloc_n(reader *r, size_t count, size_t size)
{
    void *p = count ? calloc(count, size) : NULL;
    if (count && !p)
        fmf_errf(r->err, r->err_size, "%s: out of memory", r->path);
    return p;
}

/* A count field: in [lo, hi]. */
static fm_status check_count(reader *r, const char *tag, const char *what, uint32_t v, uint32_t lo,
                             uint32_t hi)
{
    if (v < lo || v > hi) {
        fmf_errf(r->err, r->err_size, "%s: chunk %.4s: %s %lu out of range [%lu, %lu]", r->path, tag, what,
                 (unsigned long)v, (unsigned long)lo, (unsigned long)hi);
        return v > hi ? FM_E_MODEL_LIMIT : FM_E_MODEL_CORRUPT;
    }
    return FM_OK;
}

static fm_status check_len(reader *r, const char *tag, uint64_t len, uint64_t want)
{
    if (len != want) {
        fmf_errf(r->err, r->err_size, "%s: chunk %.4s: length %llu does not match its counts (%llu)",
                 r->path, tag, (unsigned long long)len, (unsigned long long)want);
        return FM_E_MODEL_CORRUPT;
    }
    return FM_OK;
}

#define TRY(expr)                  \
    do {                           \
        fm_status st_ = (expr);    \
        if (st_ != FM_OK)          \
            return st_;            \
    } while (0)
#define ALLOC(dst, count, size)                          \
    do {                                                 \
        size_t count_ = (count);                         \
        (dst) = alloc_n(r, count_, (size));              \
        if (count_ > 0 && !(dst))                        \
            return FM_E_NOMEM;                           \
    } while (0)

/* Decode one known chunk (tag) of payload length len into face. */
static fm_status read_chunk(reader *r, fmf_face *face, const char *tag, uint64_t len)
{
    uint64_t nv = (uint64_t)face->n_verts;
    size_t n3 = (size_t)nv * 3;
    uint32_t a, b, c;
    if (len < 4) {
        fmf_errf(r->err, r->err_size, "%s: chunk %.4s: too short (%llu bytes)", r->path, tag,
                 (unsigned long long)len);
        return FM_E_MODEL_CORRUPT;
    }
    TRY(rd_u32(r, &a));
    if (!memcmp(tag, "VERT", 4)) {
        TRY(check_count(r, tag, "vertex count", a, 1, FMF_MAX_VERTS));
        TRY(check_len(r, tag, len, len_vert(a)));
        face->n_verts = (int32_t)a;
        ALLOC(face->neutral, (size_t)a * 3, sizeof(float));
        return rd_f32s(r, face->neutral, (size_t)a * 3);
    }
    if (!memcmp(tag, "IDEN", 4)) {
        TRY(check_count(r, tag, "identity mode count", a, 1, FMF_MAX_MODES));
        TRY(check_len(r, tag, len, len_iden(a, nv)));
        face->n_id = (int32_t)a;
        ALLOC(face->id_sigma, a, sizeof(float));
        ALLOC(face->id_basis, (size_t)a * n3, sizeof(float));
        TRY(rd_f32s(r, face->id_sigma, a));
        return rd_f32s(r, face->id_basis, (size_t)a * n3);
    }
    if (!memcmp(tag, "EXPR", 4)) {
        TRY(check_count(r, tag, "expression count", a, 1, FMF_MAX_MODES));
        TRY(check_len(r, tag, len, len_expr(a, nv)));
        face->n_expr = (int32_t)a;
        ALLOC(face->expr_names, a, FMF_NAME_MAX);
        ALLOC(face->expr_basis, (size_t)a * n3, sizeof(float));
        for (uint32_t j = 0; j < a; j++) {
            TRY(rd_bytes(r, face->expr_names[j], FMF_NAME_MAX));
            /* Canonical form: NUL-terminated, NUL-padded. */
            size_t l = strnlen(face->expr_names[j], FMF_NAME_MAX);
            for (size_t i = l; i < FMF_NAME_MAX; i++)
                if (face->expr_names[j][i] != 0) {
                    fmf_errf(r->err, r->err_size, "%s: chunk EXPR: name %lu is not NUL-terminated and padded",
                             r->path, (unsigned long)j);
                    return FM_E_MODEL_CORRUPT;
                }
        }
        return rd_f32s(r, face->expr_basis, (size_t)a * n3);
    }
    if (!memcmp(tag, "CORE", 4)) {
        if (len < 12) {
            fmf_errf(r->err, r->err_size, "%s: chunk CORE: too short", r->path);
            return FM_E_MODEL_CORRUPT;
        }
        TRY(rd_u32(r, &b));
        TRY(rd_u32(r, &c));
        TRY(check_count(r, tag, "identity dimension", a, 1, FMF_MAX_MODES));
        TRY(check_count(r, tag, "expression dimension", b, 1, FMF_MAX_MODES));
        TRY(check_count(r, tag, "U_exp columns", c, 0, FMF_MAX_MODES));
        TRY(check_len(r, tag, len, len_core(a, b, c, nv)));
        face->core_n_id = (int32_t)a;
        face->core_n_expr = (int32_t)b;
        r->core_cols = c; /* compared with the EXPR count once every chunk is read */
        size_t ncore = n3 * a * b;
        ALLOC(face->core, ncore, sizeof(float));
        TRY(rd_f32s(r, face->core, ncore));
        ALLOC(face->core_u_exp, (size_t)b * c + 1, sizeof(float)); /* + 1: never a NULL array */
        return rd_f32s(r, face->core_u_exp, (size_t)b * c);
    }
    if (!memcmp(tag, "LMKS", 4)) {
        TRY(check_count(r, tag, "landmark count", a, 1, FMF_MAX_LANDMARKS));
        TRY(check_len(r, tag, len, len_lmks(a)));
        face->n_landmarks = (int32_t)a;
        ALLOC(face->landmarks, a, sizeof(fmf_landmark));
        for (uint32_t k = 0; k < a; k++) {
            uint8_t e[LM_SIZE];
            fmf_landmark *lm = &face->landmarks[k];
            TRY(rd_bytes(r, e, LM_SIZE));
            for (int t = 0; t < 3; t++) {
                uint32_t v = fm__get_le32(e + 4 * t);
                if (v >= nv) {
                    fmf_errf(r->err, r->err_size, "%s: landmark %lu: vertex index %lu out of range [0, %llu)",
                             r->path, (unsigned long)k, (unsigned long)v, (unsigned long long)nv);
                    return FM_E_MODEL_CORRUPT;
                }
                lm->v[t] = (int32_t)v;
                lm->w[t] = fm__bits_f32(fm__get_le32(e + 12 + 4 * t));
            }
            uint32_t flags = fm__get_le32(e + 24);
            if (flags & ~LM_FLAG_SILHOUETTE) {
                fmf_errf(r->err, r->err_size, "%s: landmark %lu: reserved flag bits set (0x%lx)", r->path,
                         (unsigned long)k, (unsigned long)flags);
                return FM_E_MODEL_CORRUPT;
            }
            lm->silhouette = (uint8_t)(flags & LM_FLAG_SILHOUETTE);
        }
        return FM_OK;
    }
    if (!memcmp(tag, "TRIS", 4)) {
        TRY(check_count(r, tag, "triangle count", a, 1, FMF_MAX_TRIS));
        TRY(check_len(r, tag, len, len_tris(a)));
        face->n_tris = (int32_t)a;
        ALLOC(face->tris, (size_t)a * 3, sizeof(int32_t));
        /* uint32 -> int32 through the same bits: every value is range-checked below. */
        TRY(rd_words(r, face->tris, (size_t)a * 3, 0));
        for (size_t i = 0; i < (size_t)a * 3; i++)
            if ((uint32_t)face->tris[i] >= nv) {
                fmf_errf(r->err, r->err_size, "%s: triangle %zu: vertex index %lu out of range [0, %llu)",
                         r->path, i / 3, (unsigned long)(uint32_t)face->tris[i], (unsigned long long)nv);
                return FM_E_MODEL_CORRUPT;
            }
        return FM_OK;
    }
    if (!memcmp(tag, "TUVS", 4)) {
        TRY(check_count(r, tag, "triangle count", a, 1, FMF_MAX_TRIS));
        TRY(check_len(r, tag, len, len_tuvs(a)));
        if (face->n_tris != (int32_t)a) {
            fmf_errf(r->err, r->err_size, "%s: chunk TUVS: %lu triangles, but TRIS has %ld (TRIS must come first)",
                     r->path, (unsigned long)a, (long)face->n_tris);
            return FM_E_MODEL_CORRUPT;
        }
        ALLOC(face->tri_uv, (size_t)a * 6, sizeof(float));
        return rd_f32s(r, face->tri_uv, (size_t)a * 6);
    }
    if (!memcmp(tag, "VRGB", 4)) {
        if (a != nv) {
            fmf_errf(r->err, r->err_size, "%s: chunk VRGB: %lu colours for %llu vertices", r->path,
                     (unsigned long)a, (unsigned long long)nv);
            return FM_E_MODEL_CORRUPT;
        }
        TRY(check_len(r, tag, len, len_vrgb(a)));
        ALLOC(face->vert_rgb, n3, 1);
        return rd_bytes(r, face->vert_rgb, n3);
    }
    /* TEXR */
    if (len < 12) {
        fmf_errf(r->err, r->err_size, "%s: chunk TEXR: too short", r->path);
        return FM_E_MODEL_CORRUPT;
    }
    TRY(rd_u32(r, &b));
    TRY(rd_u32(r, &c));
    TRY(check_count(r, tag, "texture width", a, 1, FMF_MAX_TEX_SIDE));
    TRY(check_count(r, tag, "texture height", b, 1, FMF_MAX_TEX_SIDE));
    if (c != 1 && c != 3) {
        fmf_errf(r->err, r->err_size, "%s: chunk TEXR: %lu channels (1 or 3 allowed)", r->path, (unsigned long)c);
        return FM_E_MODEL_CORRUPT;
    }
    TRY(check_len(r, tag, len, len_texr(a, b, c)));
    face->tex_w = (int32_t)a;
    face->tex_h = (int32_t)b;
    face->tex_channels = (int32_t)c;
    ALLOC(face->texture, (size_t)a * b * c, 1);
    return rd_bytes(r, face->texture, (size_t)a * b * c);
}

static const char *const known_tags[] = {"VERT", "IDEN", "EXPR", "CORE", "LMKS",
                                         "TRIS", "TUVS", "VRGB", "TEXR"};
#define N_KNOWN ((int)(sizeof known_tags / sizeof known_tags[0]))

static fm_status read_chunks(reader *r, fmf_face *face)
{
    int seen[N_KNOWN] = {0};
    int first = 1;
    while (r->pos < r->end) {
        uint8_t h[CHUNK_HEAD];
        char tag[5];
        TRY(rd_bytes(r, h, CHUNK_HEAD));
        memcpy(tag, h, 4);
        tag[4] = 0;
        uint64_t len = fm__get_le64(h + 4);
        for (int i = 0; i < 4; i++) {
            char ch = tag[i];
            if (!((ch >= 'A' && ch <= 'Z') || (ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9'))) {
                fmf_errf(r->err, r->err_size, "%s: bad chunk tag at byte %llu", r->path,
                         (unsigned long long)(r->pos - CHUNK_HEAD));
                return FM_E_MODEL_CORRUPT;
            }
        }
        if (len > r->end - r->pos) {
            fmf_errf(r->err, r->err_size, "%s: chunk %s: length %llu runs past the end of the file", r->path,
                     tag, (unsigned long long)len);
            return FM_E_MODEL_CORRUPT;
        }
        int k = 0;
        while (k < N_KNOWN && memcmp(tag, known_tags[k], 4) != 0)
            k++;
        if (first && k != 0) {
            fmf_errf(r->err, r->err_size, "%s: the first chunk must be VERT, not %s", r->path, tag);
            return FM_E_MODEL_CORRUPT;
        }
        first = 0;
        if (k == N_KNOWN) {
            /* Upper-case first letter: the chunk is needed to use the model. */
            if (tag[0] >= 'A' && tag[0] <= 'Z') {
                fmf_errf(r->err, r->err_size, "%s: unknown mandatory chunk %s (written by a newer libfm?)",
                         r->path, tag);
                return FM_E_UNSUPPORTED;
            }
            if (fseeko(r->f, (off_t)len, SEEK_CUR) != 0) {
                fmf_errf(r->err, r->err_size, "%s: seek error", r->path);
                return FM_E_IO;
            }
            r->pos += len;
            continue;
        }
        if (seen[k]++) {
            fmf_errf(r->err, r->err_size, "%s: chunk %s appears twice", r->path, tag);
            return FM_E_MODEL_CORRUPT;
        }
        uint64_t start = r->pos;
        TRY(read_chunk(r, face, tag, len));
        if (r->pos - start != len) { /* read_chunk checked the length; belt and braces */
            fmf_errf(r->err, r->err_size, "%s: chunk %s: length mismatch", r->path, tag);
            return FM_E_MODEL_CORRUPT;
        }
    }
    if (!seen[0]) {
        fmf_errf(r->err, r->err_size, "%s: no VERT chunk", r->path);
        return FM_E_MODEL_CORRUPT;
    }
    if (face->core_n_id > 0 && r->core_cols != (uint32_t)face->n_expr) {
        fmf_errf(r->err, r->err_size, "%s: chunk CORE: U_exp has %lu columns for %ld expressions", r->path,
                 (unsigned long)r->core_cols, (long)face->n_expr);
        return FM_E_MODEL_CORRUPT;
    }
    return FM_OK;
}

fm_status fmf_face_read(fmf_face *face, const char *path, char *err, size_t err_size)
{
    if (!face || !path) {
        fmf_errf(err, err_size, "fmf_face_read: no face or no path");
        return FM_E_ARG;
    }
    fmf_face_init(face);
    reader *r = malloc(sizeof *r);
    if (!r) {
        fmf_errf(err, err_size, "%s: out of memory", path);
        return FM_E_NOMEM;
    }
    memset(r, 0, offsetof(reader, buf));
    r->path = path;
    r->err = err;
    r->err_size = err_size;
    fm_status st = FM_OK;
    uint8_t h[HEADER_SIZE];
    struct stat sb;
    r->f = fopen(path, "rb");
    if (!r->f) {
        fmf_errf(err, err_size, "%s: cannot open: %s", path, strerror(errno));
        free(r);
        return FM_E_IO;
    }
    if (fstat(fileno(r->f), &sb) != 0 || !S_ISREG(sb.st_mode)) {
        fmf_errf(err, err_size, "%s: not a regular file", path);
        st = FM_E_IO;
        goto done;
    }
    uint64_t size = (uint64_t)sb.st_size;
    size_t got = fread(h, 1, HEADER_SIZE, r->f);
    if (memcmp(h, fmf_magic, got < 8 ? got : 8) != 0) {
        fmf_errf(err, err_size, "%s: not a libfm face model (bad magic)", path);
        st = FM_E_MODEL_MAGIC;
        goto done;
    }
    if (got < HEADER_SIZE) {
        fmf_errf(err, err_size, "%s: truncated: %zu bytes, shorter than the %u-byte header", path, got,
                 HEADER_SIZE);
        st = FM_E_MODEL_TRUNCATED;
        goto done;
    }
    uint16_t major = fm__get_le16(h + 8), minor = fm__get_le16(h + 10);
    if (major != FMF_VERSION_MAJOR) {
        fmf_errf(err, err_size, "%s: format version %u.%u is not supported (this libfm reads %d.x)", path,
                 major, minor, FMF_VERSION_MAJOR);
        st = FM_E_MODEL_VERSION;
        goto done;
    }
    uint32_t flags = fm__get_le32(h + 12);
    if (flags & ~(uint32_t)FMF_FLAG_IBUG68) {
        fmf_errf(err, err_size, "%s: reserved header flags are set (0x%08lx)", path,
                 (unsigned long)flags);
        st = FM_E_UNSUPPORTED;
        goto done;
    }
    uint64_t want = fm__get_le64(h + 16);
    if (size < want) {
        fmf_errf(err, err_size, "%s: truncated: %llu bytes, the header says %llu", path,
                 (unsigned long long)size, (unsigned long long)want);
        st = FM_E_MODEL_TRUNCATED;
        goto done;
    }
    if (size > want || want < HEADER_SIZE + 4) {
        fmf_errf(err, err_size, "%s: %llu bytes, but the header says %llu", path, (unsigned long long)size,
                 (unsigned long long)want);
        st = FM_E_MODEL_CORRUPT;
        goto done;
    }
    /* Pass 1: the checksum over everything but its own 4 bytes. */
    uint32_t crc = fm__crc32(0, h, HEADER_SIZE);
    uint64_t left = size - 4 - HEADER_SIZE;
    while (left > 0) {
        size_t k = left < sizeof r->buf ? (size_t)left : sizeof r->buf;
        if (fread(r->buf, 1, k, r->f) != k) {
            fmf_errf(err, err_size, "%s: read error", path);
            st = FM_E_IO;
            goto done;
        }
        crc = fm__crc32(crc, r->buf, k);
        left -= k;
    }
    uint8_t cb[4];
    if (fread(cb, 1, 4, r->f) != 4) {
        fmf_errf(err, err_size, "%s: read error", path);
        st = FM_E_IO;
        goto done;
    }
    if (fm__get_le32(cb) != crc) {
        fmf_errf(err, err_size, "%s: checksum mismatch (stored 0x%08lx, computed 0x%08lx): the file is corrupt",
                 path, (unsigned long)fm__get_le32(cb), (unsigned long)crc);
        st = FM_E_MODEL_CHECKSUM;
        goto done;
    }
    /* Pass 2: the chunks. */
    if (fseeko(r->f, HEADER_SIZE, SEEK_SET) != 0) {
        fmf_errf(err, err_size, "%s: seek error", path);
        st = FM_E_IO;
        goto done;
    }
    r->pos = HEADER_SIZE;
    r->end = size - 4;
    st = read_chunks(r, face);
    if (st == FM_OK && (flags & FMF_FLAG_IBUG68) && face->n_landmarks != 68) {
        fmf_errf(err, err_size, "%s: marked as iBUG 68 landmarks, but has %ld landmarks", path,
                 (long)face->n_landmarks);
        st = FM_E_MODEL_CORRUPT;
    }
    if (st == FM_OK) {
        face->ibug68 = (flags & FMF_FLAG_IBUG68) != 0;
        st = fmf_face_check(face, path, err, err_size);
    }
done:
    fclose(r->f);
    free(r);
    if (st != FM_OK)
        fmf_face_free(face);
    return st;
}
