/* Check suite: the face model (face.c), the .fmf file (fmf_io.c) and its
 * malformed forms, against hand-computed values. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "face/face.h"
#include "face/face_io.h"
#include "runtime/format/model_format.h" /* fm__crc32 (its check values are in test_model.c) */

static char tmpdir[512];

static void setup_tmp(void)
{
    const char *t = getenv("FM_TMP");
    snprintf(tmpdir, sizeof tmpdir, "%s", t && *t ? t : "/tmp");
}

static void tmp_path(char *buf, size_t n, const char *name)
{
    snprintf(buf, n, "%s/test_face_%s", tmpdir, name);
}

static float *dup_floats(const float *a, size_t n)
{
    float *p = malloc(n * sizeof *p);
    memcpy(p, a, n * sizeof *p);
    return p;
}

/* A 4-vertex model using every chunk. */
static void make_full(fmf_face *f)
{
    static const float neutral[12] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0.5f};
    fmf_face_init(f);
    f->n_verts = 4;
    f->neutral = dup_floats(neutral, 12);
    f->n_id = 2;
    f->id_sigma = malloc(2 * sizeof(float));
    f->id_sigma[0] = 1.0f;
    f->id_sigma[1] = 0.5f;
    f->id_basis = calloc(24, sizeof(float));
    f->id_basis[2] = 1.0f;             /* mode 0: vertex 0 +z */
    f->id_basis[12 + 3] = 0.25f;       /* mode 1: vertex 1 +x */
    f->id_basis[12 + 11] = -1.0e-30f;  /* a tiny value must survive bit-exactly */
    f->n_expr = 3;
    f->expr_names = calloc(3, FMF_NAME_MAX);
    strcpy(f->expr_names[0], "jawOpen");
    strcpy(f->expr_names[1], "eyeBlink_L");
    strcpy(f->expr_names[2], "abcdefghijklmnopqrstuvwxyz01234"); /* 31 bytes: the longest */
    f->expr_basis = calloc(36, sizeof(float));
    f->expr_basis[7] = -0.5f;          /* jawOpen: vertex 2 -y */
    f->expr_basis[12 + 10] = 0.125f;   /* eyeBlink_L: vertex 3 +y */
    f->expr_basis[24 + 0] = 3.0f;
    f->core_n_id = 2;
    f->core_n_expr = 4;
    f->core = malloc(12 * 2 * 4 * sizeof(float));
    for (int i = 0; i < 96; i++)
        f->core[i] = (float)i * 0.1f - 3.0f;
    f->core_u_exp = calloc(4 * 3, sizeof(float));
    for (int j = 0; j < 3; j++)
        f->core_u_exp[(j + 1) * 3 + j] = 1.0f;
    f->n_landmarks = 2;
    f->landmarks = calloc(2, sizeof(fmf_landmark));
    f->landmarks[0] = (fmf_landmark){{2, 2, 2}, {1, 0, 0}, 1};
    f->landmarks[1] = (fmf_landmark){{0, 1, 2}, {0.25f, 0.25f, 0.5f}, 0};
    f->n_tris = 2;
    f->tris = malloc(6 * sizeof(int32_t));
    int32_t t[6] = {0, 1, 2, 0, 2, 3};
    memcpy(f->tris, t, sizeof t);
    f->tri_uv = malloc(12 * sizeof(float));
    for (int i = 0; i < 12; i++)
        f->tri_uv[i] = (float)i / 11.0f;
    f->vert_rgb = malloc(12);
    for (int i = 0; i < 12; i++)
        f->vert_rgb[i] = (uint8_t)(i * 20);
    f->tex_w = 3;
    f->tex_h = 2;
    f->tex_channels = 3;
    f->texture = malloc(18);
    for (int i = 0; i < 18; i++)
        f->texture[i] = (uint8_t)(200 - i);
}

static unsigned char *slurp(const char *path, size_t *n)
{
    FILE *fp = fopen(path, "rb");
    ck_assert_msg(fp != NULL, "cannot open %s", path);
    fseek(fp, 0, SEEK_END);
    long len = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    unsigned char *b = malloc((size_t)len + 1);
    ck_assert_uint_eq(fread(b, 1, (size_t)len, fp), (size_t)len);
    fclose(fp);
    *n = (size_t)len;
    return b;
}

static void spit(const char *path, const unsigned char *b, size_t n)
{
    FILE *fp = fopen(path, "wb");
    ck_assert_msg(fp != NULL, "cannot create %s", path);
    ck_assert_uint_eq(fwrite(b, 1, n, fp), n);
    fclose(fp);
}

static void put32(unsigned char *p, uint32_t v)
{
    for (int i = 0; i < 4; i++)
        p[i] = (unsigned char)(v >> (8 * i));
}

/* Recompute the trailing CRC after patching bytes (to reach the checks
 * behind the checksum). */
static void fix_crc(unsigned char *b, size_t n) { put32(b + n - 4, fm__crc32(0, b, n - 4)); }

/* Offset of the payload of chunk tag in an .fmf image. */
static size_t chunk_payload(const unsigned char *b, size_t n, const char *tag)
{
    size_t at = 24;
    while (at + 12 <= n - 4) {
        uint64_t len = 0;
        for (int i = 7; i >= 0; i--)
            len = (len << 8) | b[at + 4 + (size_t)i];
        if (memcmp(b + at, tag, 4) == 0)
            return at + 12;
        at += 12 + (size_t)len;
    }
    ck_abort_msg("chunk %s not found", tag);
    return 0;
}

static void expect_read_error(const char *path, fm_status want, const char *fragment)
{
    fmf_face g;
    char err[512] = "";
    fm_status st = fmf_face_read(&g, path, err, sizeof err);
    ck_assert_msg(st == want, "%s: got %s, want %s (%s)", path, fm_status_name(st), fm_status_name(want), err);
    ck_assert_msg(strstr(err, path) != NULL, "message '%s' does not name %s", err, path);
    if (fragment)
        ck_assert_msg(strstr(err, fragment) != NULL, "message '%s' lacks '%s'", err, fragment);
    ck_assert_int_eq(g.n_verts, 0);
    ck_assert_ptr_null(g.neutral);
}

START_TEST(test_init_free_find)
{
    fmf_face f;
    memset(&f, 0x5A, sizeof f);
    fmf_face_init(&f);
    ck_assert_int_eq(f.n_verts, 0);
    ck_assert_ptr_null(f.neutral);
    ck_assert_ptr_null(f.texture);
    fmf_face_free(&f); /* empty: fine */
    fmf_face_free(NULL);
    make_full(&f);
    ck_assert_int_eq(fmf_face_find_expr(&f, "jawOpen"), 0);
    ck_assert_int_eq(fmf_face_find_expr(&f, "eyeBlink_L"), 1);
    ck_assert_int_eq(fmf_face_find_expr(&f, "eyeBlink"), -1);
    ck_assert_int_eq(fmf_face_find_expr(&f, "eyeBlink_L_"), -1);
    ck_assert_int_eq(fmf_face_find_expr(&f, NULL), -1);
    fmf_face_free(&f);
    ck_assert_int_eq(f.n_verts, 0);
    ck_assert_ptr_null(f.expr_names);
    ck_assert_int_eq(fmf_face_find_expr(&f, "jawOpen"), -1);
}
END_TEST

START_TEST(test_eval_and_landmarks)
{
    fmf_face f;
    make_full(&f);
    float out[12], p[3];
    /* NULL weights: the neutral. */
    fmf_face_eval(&f, NULL, NULL, out);
    for (int i = 0; i < 12; i++)
        ck_assert_float_eq(out[i], f.neutral[i]);
    /* w_id = (2, 4), w_ex = (1, 2, 0):
     * v0 = (0,0,0) + 2*(0,0,1) = (0,0,2); v1 = (1,0,0) + 4*(0.25,0,0) = (2,0,0);
     * v2 = (1,1,0) + 1*(0,-0.5,0) = (1,0.5,0); v3 = (0,1,0.5) + 2*(0,0.125,0) + 4*(0,0,-1e-30) = (0,1.25,0.5). */
    float wid[2] = {2, 4}, wex[3] = {1, 2, 0};
    float want[12] = {0, 0, 2, 2, 0, 0, 1, 0.5f, 0, 0, 1.25f, 0.5f};
    fmf_face_eval(&f, wid, wex, out);
    for (int i = 0; i < 12; i++)
        ck_assert_msg(fabsf(out[i] - want[i]) < 1e-6f, "eval[%d] = %g, want %g", i, (double)out[i],
                      (double)want[i]);
    /* Landmark 0 is vertex 2: equal to the mesh bit for bit. */
    fmf_face_landmark_point(&f, 0, wid, wex, p);
    ck_assert(memcmp(p, out + 6, sizeof p) == 0);
    /* Landmark 1 = 0.25 v0 + 0.25 v1 + 0.5 v2 = (0 + 0.5 + 0.5, 0 + 0 + 0.25, 0.5 + 0 + 0) = (1, 0.25, 0.5). */
    fmf_face_landmark_point(&f, 1, wid, wex, p);
    ck_assert(fabsf(p[0] - 1.0f) < 1e-6f && fabsf(p[1] - 0.25f) < 1e-6f && fabsf(p[2] - 0.5f) < 1e-6f);
    /* Neutral: 0.25 (0,0,0) + 0.25 (1,0,0) + 0.5 (1,1,0) = (0.75, 0.5, 0). */
    fmf_face_landmark_point(&f, 1, NULL, NULL, p);
    ck_assert(fabsf(p[0] - 0.75f) < 1e-6f && fabsf(p[1] - 0.5f) < 1e-6f && fabsf(p[2]) < 1e-6f);
    /* Out of range: zero, no crash. */
    p[0] = 9;
    fmf_face_landmark_point(&f, 2, NULL, NULL, p);
    ck_assert(p[0] == 0.0f && p[1] == 0.0f && p[2] == 0.0f);
    fmf_face_landmark_point(&f, -1, NULL, NULL, p);
    ck_assert(p[0] == 0.0f);
    fmf_face_free(&f);
}
END_TEST

static void assert_same_face(const fmf_face *a, const fmf_face *b)
{
    size_t n3 = (size_t)a->n_verts * 3;
    ck_assert_int_eq(a->n_verts, b->n_verts);
    ck_assert(memcmp(a->neutral, b->neutral, n3 * 4) == 0);
    ck_assert_int_eq(a->n_id, b->n_id);
    ck_assert(memcmp(a->id_basis, b->id_basis, (size_t)a->n_id * n3 * 4) == 0);
    ck_assert(memcmp(a->id_sigma, b->id_sigma, (size_t)a->n_id * 4) == 0);
    ck_assert_int_eq(a->n_expr, b->n_expr);
    ck_assert(memcmp(a->expr_basis, b->expr_basis, (size_t)a->n_expr * n3 * 4) == 0);
    for (int j = 0; j < a->n_expr; j++)
        ck_assert_str_eq(a->expr_names[j], b->expr_names[j]);
    ck_assert_int_eq(a->core_n_id, b->core_n_id);
    ck_assert_int_eq(a->core_n_expr, b->core_n_expr);
    ck_assert(memcmp(a->core, b->core, n3 * (size_t)(a->core_n_id * a->core_n_expr) * 4) == 0);
    ck_assert(memcmp(a->core_u_exp, b->core_u_exp, (size_t)(a->core_n_expr * a->n_expr) * 4) == 0);
    ck_assert_int_eq(a->n_landmarks, b->n_landmarks);
    for (int k = 0; k < a->n_landmarks; k++) {
        ck_assert(memcmp(a->landmarks[k].v, b->landmarks[k].v, sizeof a->landmarks[k].v) == 0);
        ck_assert(memcmp(a->landmarks[k].w, b->landmarks[k].w, sizeof a->landmarks[k].w) == 0);
        ck_assert_int_eq(a->landmarks[k].silhouette, b->landmarks[k].silhouette);
    }
    ck_assert_int_eq(a->n_tris, b->n_tris);
    ck_assert(memcmp(a->tris, b->tris, (size_t)a->n_tris * 12) == 0);
    ck_assert(memcmp(a->tri_uv, b->tri_uv, (size_t)a->n_tris * 24) == 0);
    ck_assert(memcmp(a->vert_rgb, b->vert_rgb, n3) == 0);
    ck_assert_int_eq(a->tex_w, b->tex_w);
    ck_assert_int_eq(a->tex_h, b->tex_h);
    ck_assert_int_eq(a->tex_channels, b->tex_channels);
    ck_assert(memcmp(a->texture, b->texture, (size_t)(a->tex_w * a->tex_h * a->tex_channels)) == 0);
}

START_TEST(test_roundtrip_full)
{
    fmf_face f, g;
    char path[600], err[512];
    make_full(&f);
    tmp_path(path, sizeof path, "full.fmf");
    ck_assert_int_eq(fmf_face_write(&f, path, err, sizeof err), FM_OK);
    ck_assert_msg(fmf_face_read(&g, path, err, sizeof err) == FM_OK, "%s", err);
    assert_same_face(&f, &g);
    /* Write what was read: the same bytes. */
    char path2[600];
    tmp_path(path2, sizeof path2, "full2.fmf");
    ck_assert_int_eq(fmf_face_write(&g, path2, err, sizeof err), FM_OK);
    size_t n1, n2;
    unsigned char *b1 = slurp(path, &n1), *b2 = slurp(path2, &n2);
    ck_assert_uint_eq(n1, n2);
    ck_assert(memcmp(b1, b2, n1) == 0);
    free(b1);
    free(b2);
    fmf_face_free(&f);
    fmf_face_free(&g);
}
END_TEST

START_TEST(test_golden_one_vertex)
{
    /* The 56-byte example of docs/face-model-format.md. */
    static const unsigned char want[56] = {
        0x89, 'F', 'M', 'F', 0x0D, 0x0A, 0x1A, 0x0A, 1, 0, 0, 0, 0, 0, 0, 0, 56, 0, 0, 0, 0, 0, 0, 0,
        'V', 'E', 'R', 'T', 16, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
        0x61, 0x08, 0x21, 0xC8};
    fmf_face f, g;
    char path[600], err[512];
    float v[3] = {0, 0, 0};
    fmf_face_init(&f);
    f.n_verts = 1;
    f.neutral = v;
    tmp_path(path, sizeof path, "one.fmf");
    ck_assert_int_eq(fmf_face_write(&f, path, err, sizeof err), FM_OK);
    size_t n;
    unsigned char *b = slurp(path, &n);
    ck_assert_uint_eq(n, sizeof want);
    ck_assert(memcmp(b, want, n) == 0);
    free(b);
    ck_assert_int_eq(fmf_face_read(&g, path, err, sizeof err), FM_OK);
    ck_assert_int_eq(g.n_verts, 1);
    ck_assert_int_eq(g.n_expr, 0);
    ck_assert_ptr_null(g.landmarks);
    fmf_face_free(&g);
}
END_TEST

/* Write the full model, return its bytes. */
static unsigned char *full_bytes(const char *path, size_t *n)
{
    fmf_face f;
    char err[512];
    make_full(&f);
    ck_assert_int_eq(fmf_face_write(&f, path, err, sizeof err), FM_OK);
    fmf_face_free(&f);
    return slurp(path, n);
}

START_TEST(test_malformed_fmf)
{
    char good[600], bad[600];
    size_t n;
    tmp_path(good, sizeof good, "good.fmf");
    tmp_path(bad, sizeof bad, "bad.fmf");
    unsigned char *b = full_bytes(good, &n);
    unsigned char *c = malloc(n + 64);

    /* Truncated: every prefix length class. */
    size_t cuts[] = {0, 5, 23, 24, 100, n / 2, n - 1};
    for (size_t i = 0; i < sizeof cuts / sizeof cuts[0]; i++) {
        spit(bad, b, cuts[i]);
        expect_read_error(bad, FM_E_MODEL_TRUNCATED,
                          "truncated");
    }
    /* A flipped bit anywhere past the header: checksum. */
    size_t at[] = {30, 200, n / 2, n - 5};
    for (size_t i = 0; i < sizeof at / sizeof at[0]; i++) {
        memcpy(c, b, n);
        c[at[i]] ^= 0x10;
        spit(bad, c, n);
        expect_read_error(bad, FM_E_MODEL_CHECKSUM, "checksum");
    }
    /* Wrong magic. */
    memcpy(c, b, n);
    c[1] = 'X';
    spit(bad, c, n);
    expect_read_error(bad, FM_E_MODEL_MAGIC, "magic");
    spit(bad, (const unsigned char *)"hello", 5);
    expect_read_error(bad, FM_E_MODEL_MAGIC, "magic");
    /* Unknown major version (checked before the checksum). */
    memcpy(c, b, n);
    c[8] = 2;
    spit(bad, c, n);
    expect_read_error(bad, FM_E_MODEL_VERSION, "version 2.0");
    /* A newer minor version is fine. */
    memcpy(c, b, n);
    c[10] = 7;
    fix_crc(c, n);
    spit(bad, c, n);
    {
        fmf_face g;
        char err[512];
        ck_assert_msg(fmf_face_read(&g, bad, err, sizeof err) == FM_OK, "%s", err);
        fmf_face_free(&g);
    }
    /* Reserved flags (bit 0 is the iBUG 68 layout: on this 2-landmark model
     * it is refused as corrupt). */
    memcpy(c, b, n);
    c[12] = 1;
    fix_crc(c, n);
    spit(bad, c, n);
    expect_read_error(bad, FM_E_MODEL_CORRUPT, "iBUG 68");
    memcpy(c, b, n);
    c[12] = 2;
    fix_crc(c, n);
    spit(bad, c, n);
    expect_read_error(bad, FM_E_UNSUPPORTED, "reserved");
    /* Trailing bytes. */
    memcpy(c, b, n);
    c[n] = 0;
    spit(bad, c, n + 1);
    expect_read_error(bad, FM_E_MODEL_CORRUPT, NULL);
    /* Landmark vertex index out of range. */
    memcpy(c, b, n);
    size_t lm = chunk_payload(c, n, "LMKS");
    put32(c + lm + 4 + 28 + 4, 4); /* landmark 1, v1 = 4 (n_verts = 4) */
    fix_crc(c, n);
    spit(bad, c, n);
    expect_read_error(bad, FM_E_MODEL_CORRUPT, "landmark 1: vertex index 4");
    /* Landmark weight not finite. */
    memcpy(c, b, n);
    put32(c + lm + 4 + 12, 0x7FC00000u);
    fix_crc(c, n);
    spit(bad, c, n);
    expect_read_error(bad, FM_E_MODEL_CORRUPT, "not finite");
    /* Reserved landmark flag. */
    memcpy(c, b, n);
    put32(c + lm + 4 + 24, 2);
    fix_crc(c, n);
    spit(bad, c, n);
    expect_read_error(bad, FM_E_MODEL_CORRUPT, "reserved flag");
    /* Triangle index out of range. */
    memcpy(c, b, n);
    size_t tr = chunk_payload(c, n, "TRIS");
    put32(c + tr + 4 + 8, 0xFFFFFFFFu);
    fix_crc(c, n);
    spit(bad, c, n);
    expect_read_error(bad, FM_E_MODEL_CORRUPT, "triangle 0");
    /* A count that disagrees with the chunk length. */
    memcpy(c, b, n);
    put32(c + tr, 3);
    fix_crc(c, n);
    spit(bad, c, n);
    expect_read_error(bad, FM_E_MODEL_CORRUPT, "length");
    /* A huge count: a limit, no giant allocation. */
    memcpy(c, b, n);
    size_t ex = chunk_payload(c, n, "EXPR");
    put32(c + ex, 0xFFFFFFF0u);
    fix_crc(c, n);
    spit(bad, c, n);
    expect_read_error(bad, FM_E_MODEL_LIMIT, "expression count");
    /* A bad name byte. */
    memcpy(c, b, n);
    c[ex + 4 + 2] = ' ';
    fix_crc(c, n);
    spit(bad, c, n);
    expect_read_error(bad, FM_E_MODEL_CORRUPT, "name");
    /* Unknown chunks: upper case = mandatory (rejected), lower case = skipped. */
    memcpy(c, b, n);
    size_t tx = chunk_payload(c, n, "TEXR") - 12;
    memcpy(c + tx, "ZZZZ", 4);
    fix_crc(c, n);
    spit(bad, c, n);
    expect_read_error(bad, FM_E_UNSUPPORTED, "ZZZZ");
    memcpy(c + tx, "zzzz", 4);
    fix_crc(c, n);
    spit(bad, c, n);
    {
        fmf_face g;
        char err[512];
        ck_assert_msg(fmf_face_read(&g, bad, err, sizeof err) == FM_OK, "%s", err);
        ck_assert_ptr_null(g.texture);
        ck_assert_int_eq(g.n_tris, 2);
        fmf_face_free(&g);
    }
    /* A chunk length past the end of the file. */
    memcpy(c, b, n);
    c[tx + 4 + 5] = 1;
    fix_crc(c, n);
    spit(bad, c, n);
    expect_read_error(bad, FM_E_MODEL_CORRUPT, "past the end");
    /* Missing file. */
    tmp_path(bad, sizeof bad, "does-not-exist.fmf");
    expect_read_error(bad, FM_E_IO, "cannot open");
    free(b);
    free(c);
}
END_TEST

START_TEST(test_write_rejects_invalid)
{
    fmf_face f;
    char path[600], err[512];
    tmp_path(path, sizeof path, "invalid.fmf");
    remove(path);
    make_full(&f);
    f.tris[4] = 4;
    ck_assert_int_eq(fmf_face_write(&f, path, err, sizeof err), FM_E_MODEL_CORRUPT);
    ck_assert(strstr(err, path) && strstr(err, "triangle 1"));
    ck_assert(fopen(path, "rb") == NULL); /* nothing written */
    f.tris[4] = 2;
    f.expr_basis[5] = NAN;
    ck_assert_int_eq(fmf_face_write(&f, path, err, sizeof err), FM_E_MODEL_CORRUPT);
    ck_assert(strstr(err, "expression basis"));
    f.expr_basis[5] = 0;
    strcpy(f.expr_names[1], "jawOpen");
    ck_assert_int_eq(fmf_face_check(&f, "m", err, sizeof err), FM_E_MODEL_CORRUPT);
    ck_assert(strstr(err, "twice"));
    strcpy(f.expr_names[1], "eyeBlink_L");
    f.landmarks[1].w[2] = 0.6f;
    ck_assert_int_eq(fmf_face_check(&f, "m", err, sizeof err), FM_E_MODEL_CORRUPT);
    ck_assert(strstr(err, "sum"));
    f.landmarks[1].w[2] = 0.5f;
    f.tex_channels = 4;
    ck_assert_int_eq(fmf_face_check(&f, "m", err, sizeof err), FM_E_MODEL_CORRUPT);
    f.tex_channels = 3;
    ck_assert_int_eq(fmf_face_check(&f, "m", err, sizeof err), FM_OK);
    /* An unwritable place: FM_E_IO naming the file. */
    ck_assert_int_eq(fmf_face_write(&f, "/nonexistent-dir/x.fmf", err, sizeof err), FM_E_IO);
    ck_assert(strstr(err, "/nonexistent-dir/x.fmf"));
    fmf_face_free(&f);
}
END_TEST

/* Random byte edits with a recomputed checksum reach every decoder path:
 * the reader must never crash, and must either succeed with a model that
 * passes fmf_face_check or fail leaving the model empty. */
START_TEST(test_mutations_fmf)
{
    char good[600], bad[600], err[512];
    size_t n;
    tmp_path(good, sizeof good, "mgood.fmf");
    tmp_path(bad, sizeof bad, "mbad.fmf");
    unsigned char *b = full_bytes(good, &n);
    unsigned char *c = malloc(n);
    uint32_t rng = 12345;
    int n_ok = 0, n_err = 0;
    for (int it = 0; it < 600; it++) {
        memcpy(c, b, n);
        int edits = 1 + it % 3;
        for (int e = 0; e < edits; e++) {
            rng = rng * 1664525u + 1013904223u;
            size_t at = 8 + (rng >> 8) % (n - 12); /* keep the magic, let the rest change */
            rng = rng * 1664525u + 1013904223u;
            c[at] = (unsigned char)(rng >> 24);
        }
        fix_crc(c, n);
        spit(bad, c, n);
        fmf_face g;
        fm_status st = fmf_face_read(&g, bad, err, sizeof err);
        if (st == FM_OK) {
            ck_assert_int_eq(fmf_face_check(&g, bad, err, sizeof err), FM_OK);
            n_ok++;
        } else {
            ck_assert_ptr_null(g.neutral);
            ck_assert_ptr_null(g.landmarks);
            ck_assert_msg(strstr(err, bad) != NULL, "%s", err);
            n_err++;
        }
        fmf_face_free(&g);
    }
    /* Both outcomes happen (float payload edits are mostly harmless). */
    ck_assert_int_gt(n_ok, 20);
    ck_assert_int_gt(n_err, 20);
    free(b);
    free(c);
}
END_TEST

int main(void)
{
    setup_tmp();
    Suite *s = suite_create("face");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, test_init_free_find);
    tcase_add_test(tc, test_eval_and_landmarks);
    tcase_add_test(tc, test_roundtrip_full);
    tcase_add_test(tc, test_golden_one_vertex);
    tcase_add_test(tc, test_malformed_fmf);
    tcase_add_test(tc, test_write_rejects_invalid);
    tcase_add_test(tc, test_mutations_fmf);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
