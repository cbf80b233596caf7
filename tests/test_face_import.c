/* Check suite: the OBJ reader, landmark maps and the importers behind
 * `fmface import`, on the hand-written fixtures in fixtures/face/ (and a
 * FaceWarehouse shape.bs made here), plus fmface run as a subprocess. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include "face/face.h"
#include "face/face_import.h"
#include "face/face_io.h"

#define FIX "fixtures/face"

static char tmpdir[512];
static const char *build_dir;

static void tmp_path(char *buf, size_t n, const char *name)
{
    snprintf(buf, n, "%s/test_face_import_%s", tmpdir, name);
}

static void expect_error(fm_status st, fm_status want, const char *err, const char *frag1, const char *frag2)
{
    ck_assert_msg(st == want, "got %s, want %s (%s)", fm_status_name(st), fm_status_name(want), err);
    ck_assert_msg(strstr(err, frag1) != NULL, "message '%s' lacks '%s'", err, frag1);
    if (frag2)
        ck_assert_msg(strstr(err, frag2) != NULL, "message '%s' lacks '%s'", err, frag2);
}

static void assert_close(float a, float b)
{
    ck_assert_msg(fabsf(a - b) < 1e-6f, "got %.9g, want %.9g", (double)a, (double)b);
}

START_TEST(test_obj_forms)
{
    fmf_obj o;
    char err[512];
    ck_assert_msg(fmf_obj_read(FIX "/poly.obj", &o, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(o.n_v, 8);
    ck_assert_int_eq(o.n_vt, 2);
    ck_assert_int_eq(o.n_vn, 1);
    ck_assert_int_eq(o.n_faces, 4);
    /* pentagon -> 3, triangle, triangle, CRLF triangle */
    ck_assert_int_eq(o.n_tris, 6);
    static const int32_t want_v[18] = {0, 1, 2, 0, 2, 3, 0, 3, 4, /* fan */
                                       4, 3, 2,                   /* -1 -2 -3 with 5 vertices */
                                       0, 1, 2, 0, 1, 2};
    static const int32_t want_t[18] = {-1, -1, -1, -1, -1, -1, -1, -1, -1, 0, 1, 0, 0, 1, 0, -1, -1, -1};
    for (int i = 0; i < 18; i++) {
        ck_assert_int_eq(o.tri_v[i], want_v[i]);
        ck_assert_int_eq(o.tri_vt[i], want_t[i]);
    }
    ck_assert_int_eq(o.n_tri_vt_missing, 12);
    assert_close(o.v[3 * 4 + 0], -1.0f);
    assert_close(o.v[3 * 4 + 1], 0.5f);
    assert_close(o.vt[2], 1.0f);
    ck_assert_str_eq(o.mtllib, "");
    ck_assert_ptr_null(o.v_rgb);
    fmf_obj_free(&o);
    ck_assert_ptr_null(o.v);
}
END_TEST

START_TEST(test_obj_quads_uvs)
{
    fmf_obj o;
    char err[512];
    ck_assert_msg(fmf_obj_read(FIX "/ict/generic_neutral_mesh.obj", &o, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(o.n_v, 5);
    ck_assert_int_eq(o.n_vt, 5);
    ck_assert_int_eq(o.n_faces, 2);
    ck_assert_int_eq(o.n_tris, 3); /* the quad split in two, plus a triangle */
    static const int32_t want[9] = {0, 1, 2, 0, 2, 3, 1, 4, 2};
    for (int i = 0; i < 9; i++) {
        ck_assert_int_eq(o.tri_v[i], want[i]);
        ck_assert_int_eq(o.tri_vt[i], want[i]);
    }
    ck_assert_int_eq(o.n_tri_vt_missing, 0);
    ck_assert_str_eq(o.mtllib, "tiny.mtl");
    fmf_obj_free(&o);
}
END_TEST

static void expect_obj_error(const char *path, const char *where, const char *what)
{
    fmf_obj o;
    char err[512] = "";
    fm_status st = fmf_obj_read(path, &o, err, sizeof err);
    expect_error(st, FM_E_PARSE, err, where, what);
    ck_assert_ptr_null(o.v);
    ck_assert_int_eq(o.n_v, 0);
}

START_TEST(test_obj_malformed)
{
    expect_obj_error(FIX "/bad/truncated.obj", FIX "/bad/truncated.obj:3:", "x y z");
    expect_obj_error(FIX "/bad/garbage.obj", FIX "/bad/garbage.obj:3:", "unknown");
    expect_obj_error(FIX "/bad/badnumber.obj", FIX "/bad/badnumber.obj:2:", "bad number");
    expect_obj_error(FIX "/bad/badindex.obj", FIX "/bad/badindex.obj:5:", "vertex index out of range");
    expect_obj_error(FIX "/bad/zeroindex.obj", FIX "/bad/zeroindex.obj:4:", "out of range");
    fmf_obj o;
    char err[512];
    expect_error(fmf_obj_read(FIX "/bad/missing.obj", &o, err, sizeof err), FM_E_IO, err,
                 FIX "/bad/missing.obj", "cannot open");
}
END_TEST

/* Write text to a scratch file and return its path. */
static const char *scratch(const char *name, const char *text)
{
    static char path[8][600];
    static int k;
    char *p = path[k++ % 8];
    tmp_path(p, 600, name);
    FILE *f = fopen(p, "wb");
    ck_assert_ptr_nonnull(f);
    fputs(text, f);
    fclose(f);
    return p;
}

START_TEST(test_obj_more_errors)
{
    fmf_obj o;
    char err[512];
    const char *p;
    p = scratch("e1.obj", "v 1 2 3 4 5\n");
    expect_error(fmf_obj_read(p, &o, err, sizeof err), FM_E_PARSE, err, ":1:", NULL);
    p = scratch("e2.obj", "v 1 2 nan\n");
    expect_error(fmf_obj_read(p, &o, err, sizeof err), FM_E_PARSE, err, ":1:", "bad number");
    p = scratch("e3.obj", "v 0 0 0\nv 1 0 0\nf 1 2\n");
    expect_error(fmf_obj_read(p, &o, err, sizeof err), FM_E_PARSE, err, ":3:", "at least 3");
    p = scratch("e4.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1/1 2/1 3/1\n");
    expect_error(fmf_obj_read(p, &o, err, sizeof err), FM_E_PARSE, err, ":4:", "texture coordinate index");
    p = scratch("e5.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 -4\n");
    expect_error(fmf_obj_read(p, &o, err, sizeof err), FM_E_PARSE, err, ":4:", "out of range");
    p = scratch("e6.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3x\n");
    expect_error(fmf_obj_read(p, &o, err, sizeof err), FM_E_PARSE, err, ":4:", "corner");
    p = scratch("e9.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nf 1/ 2 3\n");
    expect_error(fmf_obj_read(p, &o, err, sizeof err), FM_E_PARSE, err, ":5:", "texture index");
    p = scratch("e10.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nvn 0 0 1\nf 1// 2//1 3//1\n");
    expect_error(fmf_obj_read(p, &o, err, sizeof err), FM_E_PARSE, err, ":5:", "normal index");
    p = scratch("e7.obj", "vt 0.5\n");
    expect_error(fmf_obj_read(p, &o, err, sizeof err), FM_E_PARSE, err, ":1:", "vt");
    /* A number does not run into the next line. */
    p = scratch("e8.obj", "v 1 2\n3\n");
    expect_error(fmf_obj_read(p, &o, err, sizeof err), FM_E_PARSE, err, ":1:", NULL);
    /* Vertex colours are kept when every v line has them. */
    p = scratch("c.obj", "v 0 0 0 1 0 0.5\nv 1 0 0 0 1 0\n");
    ck_assert_int_eq(fmf_obj_read(p, &o, err, sizeof err), FM_OK);
    ck_assert_ptr_nonnull(o.v_rgb);
    ck_assert_int_eq(o.v_rgb[0], 255);
    ck_assert_int_eq(o.v_rgb[2], 128);
    ck_assert_int_eq(o.v_rgb[4], 255);
    fmf_obj_free(&o);
}
END_TEST

/* Random edits of a valid OBJ: never a crash; either a consistent mesh
 * (every index in range) or FM_E_PARSE naming path:line. */
START_TEST(test_obj_mutations)
{
    static const char alphabet[] = "0123456789 -+./\nvtnf#e";
    char src[] = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 1\nvn 0 0 1\n"
                 "f 1/1/1 2/2/1 3/1/1 4/2/1\nf -1 -2 -3\nf 1//1 2//1 4//1\n";
    char buf[sizeof src], path[600], err[512];
    uint32_t rng = 777;
    int n_ok = 0, n_bad = 0;
    tmp_path(path, sizeof path, "mut.obj");
    for (int it = 0; it < 400; it++) {
        memcpy(buf, src, sizeof src);
        for (int e = 0; e < 1 + it % 4; e++) {
            rng = rng * 1664525u + 1013904223u;
            size_t at = (rng >> 8) % (sizeof src - 1);
            rng = rng * 1664525u + 1013904223u;
            buf[at] = alphabet[(rng >> 16) % (sizeof alphabet - 1)];
        }
        FILE *f = fopen(path, "wb");
        fputs(buf, f);
        fclose(f);
        fmf_obj o;
        fm_status st = fmf_obj_read(path, &o, err, sizeof err);
        if (st == FM_OK) {
            for (int32_t i = 0; i < 3 * o.n_tris; i++) {
                ck_assert(o.tri_v[i] >= 0 && o.tri_v[i] < o.n_v);
                ck_assert(o.tri_vt[i] >= -1 && o.tri_vt[i] < o.n_vt);
            }
            n_ok++;
        } else {
            ck_assert_int_eq(st, FM_E_PARSE);
            ck_assert_msg(strncmp(err, path, strlen(path)) == 0 && err[strlen(path)] == ':', "%s", err);
            ck_assert_ptr_null(o.v);
            n_bad++;
        }
        fmf_obj_free(&o);
    }
    ck_assert_int_gt(n_ok, 10);
    ck_assert_int_gt(n_bad, 10);
}
END_TEST

START_TEST(test_landmark_map)
{
    fmf_landmark *lm;
    int32_t n;
    char err[512];
    ck_assert_msg(fmf_landmark_map_read(FIX "/bary_map.txt", 5, &lm, &n, NULL, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(n, 3);
    ck_assert_int_eq(lm[0].v[0], 0);
    ck_assert_int_eq(lm[0].v[2], 2);
    assert_close(lm[0].w[2], 0.5f);
    ck_assert_int_eq(lm[1].v[0], 3);
    ck_assert_int_eq(lm[1].v[1], 3);
    ck_assert_int_eq(lm[1].v[2], 3);
    assert_close(lm[1].w[0], 1.0f);
    assert_close(lm[1].w[1], 0.0f);
    ck_assert_int_eq(lm[2].v[1], 4);
    free(lm);
    /* Out of order is fine. */
    const char *p = scratch("order.txt", "1 2\n0 4\n");
    ck_assert_int_eq(fmf_landmark_map_read(p, 5, &lm, &n, NULL, err, sizeof err), FM_OK);
    ck_assert_int_eq(n, 2);
    ck_assert_int_eq(lm[0].v[0], 4);
    free(lm);
    expect_error(fmf_landmark_map_read(FIX "/bad/landmarks_badline.txt", 5, &lm, &n, NULL, err, sizeof err), FM_E_PARSE,
                 err, FIX "/bad/landmarks_badline.txt:3:", "index vertex");
    expect_error(fmf_landmark_map_read(FIX "/bad/landmarks_range.txt", 5, &lm, &n, NULL, err, sizeof err), FM_E_PARSE,
                 err, FIX "/bad/landmarks_range.txt:2:", "99");
    expect_error(fmf_landmark_map_read(FIX "/bad/landmarks_sum.txt", 5, &lm, &n, NULL, err, sizeof err), FM_E_PARSE,
                 err, FIX "/bad/landmarks_sum.txt:1:", "sum");
    expect_error(fmf_landmark_map_read(FIX "/bad/landmarks_gap.txt", 5, &lm, &n, NULL, err, sizeof err), FM_E_PARSE,
                 err, FIX "/bad/landmarks_gap.txt", "landmark 1 is missing");
    p = scratch("dup.txt", "0 1\n0 2\n");
    expect_error(fmf_landmark_map_read(p, 5, &lm, &n, NULL, err, sizeof err), FM_E_PARSE, err, ":2:", "line 1");
    p = scratch("w.txt", "0 1 2 3 0.5 0.5 x\n");
    expect_error(fmf_landmark_map_read(p, 5, &lm, &n, NULL, err, sizeof err), FM_E_PARSE, err, ":1:", "weight");
    ck_assert_ptr_null(lm);
    /* The map's own silhouette line flags its jaw line, anywhere in the file. */
    p = scratch("sil.txt", "0 1\n1 2\nsilhouette 0,2-3 # the jaw\n2 3\n3 4\n4 0\n");
    ck_assert_msg(fmf_landmark_map_read(p, 5, &lm, &n, NULL, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(n, 5);
    for (int k = 0; k < 5; k++)
        ck_assert_int_eq(lm[k].silhouette, k == 0 || k == 2 || k == 3);
    free(lm);
    p = scratch("sil_range.txt", "0 1\n1 2\nsilhouette 0-2\n");
    expect_error(fmf_landmark_map_read(p, 5, &lm, &n, NULL, err, sizeof err), FM_E_PARSE, err, ":3:", "does not exist");
    p = scratch("sil_twice.txt", "silhouette 0\n0 1\nsilhouette 0\n");
    expect_error(fmf_landmark_map_read(p, 5, &lm, &n, NULL, err, sizeof err), FM_E_PARSE, err, ":3:", "second");
    p = scratch("sil_bad.txt", "0 1\nsilhouette\n");
    expect_error(fmf_landmark_map_read(p, 5, &lm, &n, NULL, err, sizeof err), FM_E_PARSE, err, ":2:", "silhouette SPEC");
    p = scratch("sil_list.txt", "0 1\nsilhouette x\n");
    expect_error(fmf_landmark_map_read(p, 5, &lm, &n, NULL, err, sizeof err), FM_E_PARSE, err, ":2:", "expected a list");
    ck_assert_ptr_null(lm);
    /* "layout ibug68": only on a map of 68 points, once, and only that name. */
    char map68[68 * 8 + 32] = "layout ibug68\n";
    for (int k = 0; k < 68; k++)
        snprintf(map68 + strlen(map68), sizeof map68 - strlen(map68), "%d %d\n", k, k % 5);
    int32_t ibug = -1;
    p = scratch("ibug.txt", map68);
    ck_assert_msg(fmf_landmark_map_read(p, 5, &lm, &n, &ibug, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(n, 68);
    ck_assert_int_eq(ibug, 1);
    free(lm);
    p = scratch("no_layout.txt", map68 + strlen("layout ibug68\n"));
    ck_assert_msg(fmf_landmark_map_read(p, 5, &lm, &n, &ibug, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(ibug, 0);
    free(lm);
    p = scratch("layout5.txt", "layout ibug68\n0 1\n1 2\n");
    expect_error(fmf_landmark_map_read(p, 5, &lm, &n, &ibug, err, sizeof err), FM_E_PARSE, err, ":1:", "2 landmarks");
    p = scratch("layout_other.txt", "layout tf68\n0 1\n");
    expect_error(fmf_landmark_map_read(p, 5, &lm, &n, &ibug, err, sizeof err), FM_E_PARSE, err, ":1:", "layout ibug68");
    p = scratch("layout_twice.txt", "layout ibug68\n0 1\nlayout ibug68\n");
    expect_error(fmf_landmark_map_read(p, 5, &lm, &n, &ibug, err, sizeof err), FM_E_PARSE, err, ":3:", "second");
    ck_assert_ptr_null(lm);
}
END_TEST

START_TEST(test_silhouette_spec)
{
    fmf_face f;
    char err[256];
    fmf_face_init(&f);
    f.n_landmarks = 30;
    f.landmarks = calloc(30, sizeof *f.landmarks);
    ck_assert_int_eq(fmf_set_silhouette(&f, "0-14", err, sizeof err), FM_OK);
    for (int k = 0; k < 30; k++)
        ck_assert_int_eq(f.landmarks[k].silhouette, k <= 14);
    ck_assert_int_eq(fmf_set_silhouette(&f, "3,5-6,29", err, sizeof err), FM_OK);
    for (int k = 0; k < 30; k++)
        ck_assert_int_eq(f.landmarks[k].silhouette, k == 3 || k == 5 || k == 6 || k == 29);
    ck_assert_int_eq(fmf_set_silhouette(&f, "none", err, sizeof err), FM_OK);
    for (int k = 0; k < 30; k++)
        ck_assert_int_eq(f.landmarks[k].silhouette, 0);
    ck_assert_int_eq(fmf_set_silhouette(&f, "0-30", err, sizeof err), FM_E_ARG);
    ck_assert(strstr(err, "30"));
    ck_assert_int_eq(fmf_set_silhouette(&f, "5-2", err, sizeof err), FM_E_ARG);
    ck_assert_int_eq(fmf_set_silhouette(&f, "1,,2", err, sizeof err), FM_E_ARG);
    ck_assert_int_eq(fmf_set_silhouette(&f, "a", err, sizeof err), FM_E_ARG);
    ck_assert_int_eq(fmf_set_silhouette(&f, "", err, sizeof err), FM_E_ARG);
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_import_ict)
{
    fmf_face f;
    char err[512];
    ck_assert_msg(fmf_import_ict(FIX "/ict", NULL, &f, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(f.n_verts, 5);
    ck_assert_int_eq(f.n_id, 2);
    ck_assert_int_eq(f.n_expr, 2);
    ck_assert_str_eq(f.expr_names[0], "jawOpen");
    ck_assert_str_eq(f.expr_names[1], "mouthSmile_L");
    /* identity000: vertex 0 +1 z; identity001: all +0.5 x */
    for (int i = 0; i < 15; i++) {
        assert_close(f.id_basis[i], i == 2 ? 1.0f : 0.0f);
        assert_close(f.id_basis[15 + i], i % 3 == 0 ? 0.5f : 0.0f);
        assert_close(f.expr_basis[i], i == 10 ? 1.0f : 0.0f);      /* jawOpen: v3 +1 y */
        assert_close(f.expr_basis[15 + i], i == 13 ? 1.0f : 0.0f); /* smile: v4 +1 y (CRLF file) */
    }
    assert_close(f.id_sigma[0], 1.0f);
    ck_assert_int_eq(f.n_tris, 3);
    ck_assert_ptr_nonnull(f.tri_uv);
    /* Triangle 2 = (1, 4, 2) with UVs (1,0) (0.75,0.5) (1,1). */
    static const float uv2[6] = {1, 0, 0.75f, 0.5f, 1, 1};
    for (int i = 0; i < 6; i++)
        assert_close(f.tri_uv[12 + i], uv2[i]);
    ck_assert_int_eq(f.n_landmarks, 18);
    for (int k = 0; k < 18; k++) {
        ck_assert_int_eq(f.landmarks[k].v[0], k % 5);
        ck_assert_int_eq(f.landmarks[k].silhouette, k <= 16); /* ICT's own map: jaw 0-16 */
    }
    ck_assert_ptr_null(f.texture);
    fmf_face_free(&f);

    /* A barycentric map and a silhouette list replace the own landmarks. */
    fmf_import_opts o;
    memset(&o, 0, sizeof o);
    o.landmarks = FIX "/bary_map.txt";
    o.silhouette = "0,2";
    o.scale = 2.0f;
    ck_assert_msg(fmf_import_ict(FIX "/ict", &o, &f, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(f.n_landmarks, 3);
    ck_assert_int_eq(f.landmarks[0].silhouette, 1);
    ck_assert_int_eq(f.landmarks[1].silhouette, 0);
    ck_assert_int_eq(f.landmarks[2].silhouette, 1);
    assert_close(f.neutral[3 * 4], 4.0f);      /* scaled */
    assert_close(f.expr_basis[10], 2.0f);      /* scaled delta */
    float p[3];
    fmf_face_landmark_point(&f, 0, NULL, NULL, p); /* 2 * (0.25 v0 + 0.25 v1 + 0.5 v2) = (1.5, 1, 0) */
    assert_close(p[0], 1.5f);
    assert_close(p[1], 1.0f);
    fmf_face_free(&f);

    /* A map with its own silhouette line: the default without --silhouette;
     * --silhouette replaces it, "none" (fmface --no-silhouette) clears it. */
    memset(&o, 0, sizeof o);
    o.landmarks = scratch("ict_sil.txt", "silhouette 1\n0 0\n1 1\n2 2\n");
    ck_assert_msg(fmf_import_ict(FIX "/ict", &o, &f, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(f.n_landmarks, 3);
    for (int k = 0; k < 3; k++)
        ck_assert_int_eq(f.landmarks[k].silhouette, k == 1);
    fmf_face_free(&f);
    o.silhouette = "2";
    ck_assert_msg(fmf_import_ict(FIX "/ict", &o, &f, err, sizeof err) == FM_OK, "%s", err);
    for (int k = 0; k < 3; k++)
        ck_assert_int_eq(f.landmarks[k].silhouette, k == 2);
    fmf_face_free(&f);
    o.silhouette = "none";
    ck_assert_msg(fmf_import_ict(FIX "/ict", &o, &f, err, sizeof err) == FM_OK, "%s", err);
    for (int k = 0; k < 3; k++)
        ck_assert_int_eq(f.landmarks[k].silhouette, 0);
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_import_ict_malformed)
{
    fmf_face f;
    char err[512];
    expect_error(fmf_import_ict(FIX "/bad/ict_count", NULL, &f, err, sizeof err), FM_E_PARSE, err,
                 FIX "/bad/ict_count/jawOpen.obj:5:", "ends after 4 vertices");
    ck_assert_msg(strstr(err, FIX "/bad/ict_count/generic_neutral_mesh.obj has 5"), "%s", err);
    ck_assert_int_eq(f.n_verts, 0);
    fmf_import_opts o;
    memset(&o, 0, sizeof o);
    o.landmarks = FIX "/bad/landmarks_badline.txt";
    expect_error(fmf_import_ict(FIX "/ict", &o, &f, err, sizeof err), FM_E_PARSE, err,
                 FIX "/bad/landmarks_badline.txt:3:", NULL);
    o.landmarks = NULL;
    o.silhouette = "0-40";
    expect_error(fmf_import_ict(FIX "/ict", &o, &f, err, sizeof err), FM_E_ARG, err, "0-40", NULL);
    expect_error(fmf_import_ict(FIX "/nowhere", NULL, &f, err, sizeof err), FM_E_IO, err,
                 FIX "/nowhere/generic_neutral_mesh.obj", NULL);
}
END_TEST

START_TEST(test_import_obj_dir)
{
    fmf_face f;
    char err[512];
    ck_assert_msg(fmf_import_obj(FIX "/objdir", NULL, &f, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(f.n_verts, 4);
    ck_assert_int_eq(f.n_id, 0);
    ck_assert_int_eq(f.n_expr, 2); /* teeth.obj (3 vertices) is skipped */
    ck_assert_str_eq(f.expr_names[0], "eyeBlink_L");
    ck_assert_str_eq(f.expr_names[1], "mouthSmile_L");
    assert_close(f.expr_basis[10], -0.5f);
    assert_close(f.expr_basis[12 + 4], 0.25f);
    ck_assert_int_eq(f.n_tris, 2);
    assert_close(f.tri_uv[6 + 4], 0.0f);  /* tri 1 corner 2 = vt 4 = (0, 1) */
    assert_close(f.tri_uv[6 + 5], 1.0f);
    ck_assert_int_eq(f.tex_w, 2);
    ck_assert_int_eq(f.tex_h, 2);
    ck_assert_int_eq(f.tex_channels, 3);
    static const uint8_t px[12] = {255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255};
    ck_assert(memcmp(f.texture, px, 12) == 0);
    ck_assert_int_eq(f.n_landmarks, 0);
    fmf_face_free(&f);
}
END_TEST

/* Make a scratch directory with the given files. */
static void make_dir(const char *dir, const char *const *names, const char *const *texts, int n)
{
    mkdir(dir, 0777);
    for (int i = 0; i < n; i++) {
        char p[800];
        snprintf(p, sizeof p, "%s/%s", dir, names[i]);
        FILE *f = fopen(p, "wb");
        ck_assert_ptr_nonnull(f);
        fputs(texts[i], f);
        fclose(f);
    }
}

START_TEST(test_import_obj_names)
{
    char dir[600], err[512];
    fmf_face f;
    tmp_path(dir, sizeof dir, "objnames");
    static const char *const names[] = {"base_neutral.obj", "blendshape_names.txt", "b.obj", "a.obj"};
    static const char *const texts[] = {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "# order\nb\na\n",
                                        "v 0 0 1\nv 1 0 0\nv 0 1 0\n", "v 0 0 0\nv 1 0 0\nv 0 1 2\n"};
    make_dir(dir, names, texts, 4);
    ck_assert_msg(fmf_import_obj(dir, NULL, &f, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(f.n_expr, 2);
    ck_assert_str_eq(f.expr_names[0], "b");
    ck_assert_str_eq(f.expr_names[1], "a");
    assert_close(f.expr_basis[2], 1.0f);
    assert_close(f.expr_basis[9 + 8], 2.0f);
    ck_assert_ptr_null(f.tri_uv);
    ck_assert_ptr_null(f.texture);
    fmf_face_free(&f);
    /* A named shape with the wrong vertex count is an error naming it. */
    static const char *const bad_t[] = {"v 0 0 0\nv 1 0 0\n"};
    static const char *const bad_n[] = {"a.obj"};
    make_dir(dir, bad_n, bad_t, 1);
    expect_error(fmf_import_obj(dir, NULL, &f, err, sizeof err), FM_E_PARSE, err, "/a.obj:2:", "inconsistent");
    /* One vertex too many: the line of the extra vertex. */
    static const char *const more_t[] = {"# more\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 9 9 9\n"};
    make_dir(dir, bad_n, more_t, 1);
    expect_error(fmf_import_obj(dir, NULL, &f, err, sizeof err), FM_E_PARSE, err, "/a.obj:5: vertex 4", NULL);
    /* A missing named shape. */
    static const char *const miss_n[] = {"blendshape_names.txt"};
    static const char *const miss_t[] = {"b\nzz\n"};
    make_dir(dir, miss_n, miss_t, 1);
    expect_error(fmf_import_obj(dir, NULL, &f, err, sizeof err), FM_E_IO, err, "/zz.obj", NULL);
}
END_TEST

static void put32(FILE *f, uint32_t v)
{
    unsigned char b[4] = {(unsigned char)v, (unsigned char)(v >> 8), (unsigned char)(v >> 16),
                          (unsigned char)(v >> 24)};
    fwrite(b, 1, 4, f);
}

static void putf(FILE *f, float x)
{
    uint32_t u;
    memcpy(&u, &x, 4);
    put32(f, u);
}

/* shape.bs with n_shapes = 2, n_verts = 3: B_s vertex v = (v + 10 s, s, 0.5 v). */
static void write_shape_bs(const char *path, int truncate)
{
    FILE *f = fopen(path, "wb");
    put32(f, 2);
    put32(f, 3);
    put32(f, 1);
    for (int s = 0; s < 3; s++)
        for (int v = 0; v < 3; v++) {
            if (truncate && s == 2 && v == 2)
                break;
            putf(f, (float)(v + 10 * s));
            putf(f, (float)s);
            putf(f, 0.5f * (float)v);
        }
    fclose(f);
}

START_TEST(test_import_facewarehouse)
{
    char bs[600], core[600], err[512];
    fmf_face f;
    tmp_path(bs, sizeof bs, "shape.bs");
    write_shape_bs(bs, 0);
    ck_assert_msg(fmf_import_facewarehouse(bs, NULL, &f, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(f.n_verts, 3);
    ck_assert_int_eq(f.n_expr, 2);
    ck_assert_str_eq(f.expr_names[0], "fw_expr_01");
    ck_assert_str_eq(f.expr_names[1], "fw_expr_02");
    assert_close(f.neutral[3 * 2 + 2], 1.0f);
    for (int s = 1; s <= 2; s++)
        for (int v = 0; v < 3; v++) {
            const float *d = f.expr_basis + (s - 1) * 9 + v * 3;
            assert_close(d[0], 10.0f * (float)s);
            assert_close(d[1], (float)s);
            assert_close(d[2], 0.0f);
        }
    ck_assert_int_eq(f.core_n_id, 0);
    fmf_face_free(&f);

    /* Core tensor, order expr,id,vert: dims (3, 2, 3 vertices), value = 100 e + 10 i + c. */
    tmp_path(core, sizeof core, "core.bin");
    FILE *fp = fopen(core, "wb");
    put32(fp, 3);
    put32(fp, 2);
    put32(fp, 3);
    for (int e = 0; e < 3; e++)
        for (int i = 0; i < 2; i++)
            for (int c = 0; c < 9; c++)
                putf(fp, (float)(100 * e + 10 * i + c));
    fclose(fp);
    fmf_import_opts o;
    memset(&o, 0, sizeof o);
    o.core = core;
    o.core_order = "expr,id,vert";
    ck_assert_msg(fmf_import_facewarehouse(bs, &o, &f, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(f.core_n_id, 2);
    ck_assert_int_eq(f.core_n_expr, 3);
    for (int c = 0; c < 9; c++)
        for (int i = 0; i < 2; i++)
            for (int e = 0; e < 3; e++)
                assert_close(f.core[(c * 2 + i) * 3 + e], (float)(100 * e + 10 * i + c));
    /* u_exp: named expression j -> tensor expression j + 1 */
    for (int e = 0; e < 3; e++)
        for (int j = 0; j < 2; j++)
            assert_close(f.core_u_exp[e * 2 + j], e == j + 1 ? 1.0f : 0.0f);
    /* and it round-trips through the file */
    char out[600];
    fmf_face g;
    tmp_path(out, sizeof out, "fw.fmf");
    ck_assert_int_eq(fmf_face_write(&f, out, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmf_face_read(&g, out, err, sizeof err), FM_OK);
    ck_assert(memcmp(f.core, g.core, 54 * sizeof(float)) == 0);
    ck_assert(memcmp(f.core_u_exp, g.core_u_exp, 6 * sizeof(float)) == 0);
    fmf_face_free(&g);
    fmf_face_free(&f);
    /* The default order reads the same file as id=3, expr=2: wrong expression count. */
    o.core_order = NULL;
    expect_error(fmf_import_facewarehouse(bs, &o, &f, err, sizeof err), FM_E_UNSUPPORTED, err, core,
                 "expression dimension");
    o.core_order = "expr,vert";
    expect_error(fmf_import_facewarehouse(bs, &o, &f, err, sizeof err), FM_E_ARG, err, "--core-order", NULL);
    /* Names file with the wrong count. */
    memset(&o, 0, sizeof o);
    o.names = scratch("fwnames.txt", "open\n");
    expect_error(fmf_import_facewarehouse(bs, &o, &f, err, sizeof err), FM_E_PARSE, err, "fwnames.txt",
                 "1 names");
    o.names = scratch("fwnames.txt", "open\nclose\n");
    ck_assert_int_eq(fmf_import_facewarehouse(bs, &o, &f, err, sizeof err), FM_OK);
    ck_assert_str_eq(f.expr_names[1], "close");
    fmf_face_free(&f);
    /* Truncated shape.bs. */
    write_shape_bs(bs, 1);
    expect_error(fmf_import_facewarehouse(bs, NULL, &f, err, sizeof err), FM_E_MODEL_TRUNCATED, err, bs,
                 "truncated");
}
END_TEST

/* Run a shell command, capture stdout+stderr into out; the exit status. */
static int run(const char *cmd, char *out, size_t n)
{
    FILE *p = popen(cmd, "r");
    ck_assert_ptr_nonnull(p);
    size_t got = fread(out, 1, n - 1, p);
    out[got] = 0;
    int st = pclose(p);
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

START_TEST(test_fmface_tool)
{
    char cmd[2048], out[8192], model[600];
    tmp_path(model, sizeof model, "tool.fmf");
    snprintf(cmd, sizeof cmd, "%s/bin/fmface import ict " FIX "/ict %s -q 2>&1", build_dir, model);
    ck_assert_msg(run(cmd, out, sizeof out) == 0, "%s", out);
    snprintf(cmd, sizeof cmd, "%s/bin/fmface info %s 2>&1", build_dir, model);
    ck_assert_msg(run(cmd, out, sizeof out) == 0, "%s", out);
    ck_assert_msg(strstr(out, "vertices      5\n"), "%s", out);
    ck_assert_msg(strstr(out, "identity      2 modes"), "%s", out);
    ck_assert_msg(strstr(out, "expressions   2\n  jawOpen mouthSmile_L"), "%s", out);
    ck_assert_msg(strstr(out, "landmarks     18 (18 vertex, 0 barycentric; 17 silhouette: 0-16)"), "%s", out);
    /* --no-silhouette: the opt-out of the layout's jaw line */
    snprintf(cmd, sizeof cmd, "%s/bin/fmface import ict " FIX "/ict %s -q --no-silhouette 2>&1 && %s/bin/fmface info %s",
             build_dir, model, build_dir, model);
    ck_assert_msg(run(cmd, out, sizeof out) == 0, "%s", out);
    ck_assert_msg(strstr(out, "landmarks     18 (18 vertex, 0 barycentric; 0 silhouette"), "%s", out);
    ck_assert_msg(strstr(out, "triangles     3\n"), "%s", out);
    /* import obj with the texture */
    const char *map = scratch("objmap.txt", "0 0\n1 0 1 2 0.2 0.3 0.5\n2 1 2 3 0.5 0.5 0\n");
    snprintf(cmd, sizeof cmd, "%s/bin/fmface import obj " FIX "/objdir %s --landmarks %s --silhouette 1 2>&1 && "
             "%s/bin/fmface info %s", build_dir, model, map, build_dir, model);
    ck_assert_msg(run(cmd, out, sizeof out) == 0, "%s", out);
    ck_assert_msg(strstr(out, "skipped"), "%s", out); /* the note about teeth.obj */
    ck_assert_msg(strstr(out, "texture       2x2 RGB"), "%s", out);
    ck_assert_msg(strstr(out, "landmarks     3 (1 vertex, 2 barycentric; 1 silhouette: 1)"), "%s", out);
    /* errors: non-zero exit, message naming the file and line */
    snprintf(cmd, sizeof cmd, "%s/bin/fmface import ict " FIX "/ict %s --landmarks " FIX
             "/bad/landmarks_badline.txt 2>&1", build_dir, model);
    ck_assert_int_eq(run(cmd, out, sizeof out), 1);
    ck_assert_msg(strstr(out, FIX "/bad/landmarks_badline.txt:3:"), "%s", out);
    /* the model written before is untouched */
    snprintf(cmd, sizeof cmd, "%s/bin/fmface info %s 2>&1", build_dir, model);
    ck_assert_int_eq(run(cmd, out, sizeof out), 0);
    ck_assert_msg(strstr(out, "texture       2x2 RGB"), "%s", out);
    snprintf(cmd, sizeof cmd, "%s/bin/fmface info " FIX "/poly.obj 2>&1", build_dir);
    ck_assert_int_eq(run(cmd, out, sizeof out), 1);
    ck_assert_msg(strstr(out, FIX "/poly.obj") && strstr(out, "magic"), "%s", out);
    snprintf(cmd, sizeof cmd, "%s/bin/fmface import ict 2>&1", build_dir);
    ck_assert_int_eq(run(cmd, out, sizeof out), 2);
    snprintf(cmd, sizeof cmd, "%s/bin/fmface --help 2>&1", build_dir);
    ck_assert_int_eq(run(cmd, out, sizeof out), 0);
    ck_assert_msg(strstr(out, "import ict DIR OUT"), "%s", out);
    snprintf(cmd, sizeof cmd, "%s/bin/fmface import --help 2>&1", build_dir);
    ck_assert_int_eq(run(cmd, out, sizeof out), 0);
    ck_assert_msg(strstr(out, "--landmarks MAP"), "%s", out);
}
END_TEST

static int same_file(const char *a, const char *b)
{
    FILE *fa = fopen(a, "rb"), *fb = fopen(b, "rb");
    int same = fa && fb;
    while (same) {
        int ca = fgetc(fa), cb = fgetc(fb);
        if (ca != cb)
            same = 0;
        if (ca == EOF)
            break;
    }
    if (fa)
        fclose(fa);
    if (fb)
        fclose(fb);
    return same;
}

/* fmface synth: deterministic per seed, and the procedural model round-trips
 * through the file byte for byte. */
START_TEST(test_fmface_synth)
{
    char cmd[2048], out[8192], a[600], b[600], c[600], d[600], err[512];
    tmp_path(a, sizeof a, "synth_a.fmf");
    tmp_path(b, sizeof b, "synth_b.fmf");
    tmp_path(c, sizeof c, "synth_c.fmf");
    tmp_path(d, sizeof d, "synth_d.fmf");
    snprintf(cmd, sizeof cmd, "%s/bin/fmface synth %s --seed 7 2>&1 && %s/bin/fmface synth %s --seed 7 2>&1 && "
             "%s/bin/fmface synth %s --seed 8 2>&1", build_dir, a, build_dir, b, build_dir, c);
    ck_assert_msg(run(cmd, out, sizeof out) == 0, "%s", out);
    ck_assert(same_file(a, b));
    ck_assert(!same_file(a, c));
    fmf_face f;
    ck_assert_msg(fmf_face_read(&f, a, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_gt(f.n_verts, 0);
    ck_assert_int_eq(f.n_landmarks, 68);
    ck_assert_int_ge(fmf_face_find_expr(&f, "jawOpen"), 0);
    ck_assert_int_eq(fmf_face_write(&f, d, err, sizeof err), FM_OK);
    fmf_face_free(&f);
    ck_assert(same_file(a, d));
    snprintf(cmd, sizeof cmd, "%s/bin/fmface info %s", build_dir, a);
    ck_assert_int_eq(run(cmd, out, sizeof out), 0);
    ck_assert_msg(strstr(out, "landmarks     68 ("), "%s", out);
    snprintf(cmd, sizeof cmd, "%s/bin/fmface synth %s --seed x 2>&1", build_dir, a);
    ck_assert_int_eq(run(cmd, out, sizeof out), 2);
    /* Outputs that are not files are refused, naming them (docs/bad-inputs.md):
     * a device stays a device, a directory is found before the import. */
    snprintf(cmd, sizeof cmd, "%s/bin/fmface synth /dev/full 2>&1", build_dir);
    ck_assert_int_eq(run(cmd, out, sizeof out), 1);
    ck_assert_msg(strstr(out, "/dev/full: not a regular file"), "%s", out);
    struct stat sb;
    ck_assert_int_eq(stat("/dev/full", &sb), 0);
    ck_assert(S_ISCHR(sb.st_mode));
    snprintf(cmd, sizeof cmd, "%s/bin/fmface import ict " FIX "/ict %s 2>&1", build_dir,
             build_dir);
    ck_assert_int_eq(run(cmd, out, sizeof out), 1);
    ck_assert_msg(strstr(out, "is a directory") && !strstr(out, "wrote"), "%s", out);
    snprintf(cmd, sizeof cmd, "%s/bin/fmface synth --help", build_dir);
    ck_assert_int_eq(run(cmd, out, sizeof out), 0);
    ck_assert_msg(strstr(out, "--seed S"), "%s", out);
}
END_TEST

int main(void)
{
    const char *t = getenv("FM_TMP");
    snprintf(tmpdir, sizeof tmpdir, "%s", t && *t ? t : "/tmp");
    build_dir = getenv("FM_BUILD");
    if (!build_dir || !*build_dir)
        build_dir = "build";
    Suite *s = suite_create("face_import");
    TCase *tc = tcase_create("import");
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, test_obj_forms);
    tcase_add_test(tc, test_obj_quads_uvs);
    tcase_add_test(tc, test_obj_malformed);
    tcase_add_test(tc, test_obj_more_errors);
    tcase_add_test(tc, test_obj_mutations);
    tcase_add_test(tc, test_landmark_map);
    tcase_add_test(tc, test_silhouette_spec);
    tcase_add_test(tc, test_import_ict);
    tcase_add_test(tc, test_import_ict_malformed);
    tcase_add_test(tc, test_import_obj_dir);
    tcase_add_test(tc, test_import_obj_names);
    tcase_add_test(tc, test_import_facewarehouse);
    tcase_add_test(tc, test_fmface_tool);
    tcase_add_test(tc, test_fmface_synth);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
