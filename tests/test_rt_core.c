/* Check suite: status strings, version, image checks and the geometry core,
 * against hand-computed values. */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fm.h"
#include "runtime/geometry.h"

#define TOL 1e-5f

static void assert_vec(const float *a, const float *b, int n, float tol)
{
    for (int i = 0; i < n; i++)
        ck_assert_msg(fabsf(a[i] - b[i]) <= tol, "element %d: got %.7g, want %.7g", i, (double)a[i],
                      (double)b[i]);
}

START_TEST(test_version_and_status)
{
    ck_assert_uint_eq(fm_version_number(), FM_VERSION_NUMBER);
    ck_assert_str_eq(fm_version(), "0.4.0");
    ck_assert_str_eq(fm_strerror(FM_OK), "success");
    ck_assert_str_eq(fm_strerror(FM_E_MODEL_MAGIC), "not a libfm model (bad magic)");
    ck_assert_str_eq(fm_strerror(-7), "unknown error");
    ck_assert_str_eq(fm_strerror(9999), "unknown error");
    ck_assert_str_eq(fm_status_name(FM_E_MODEL_CHECKSUM), "FM_E_MODEL_CHECKSUM");
    /* The values are a stable contract. */
    ck_assert_int_eq(FM_E_ARG, 1);
    ck_assert_int_eq(FM_E_MODEL_MAGIC, 10);
    ck_assert_int_eq(FM_E_IMAGE, 20);
    ck_assert_int_eq(FM_E_IO, 30);
}
END_TEST

START_TEST(test_image_check)
{
    static uint8_t buf[64];
    fm_image im = {buf, 8, 4, 8, 1};
    ck_assert_int_eq(fm_image_check(&im), FM_OK);
    im.stride = 7; /* too short for 8 pixels */
    ck_assert_int_eq(fm_image_check(&im), FM_E_IMAGE);
    /* YUYV: 4 pixels of 2 bytes in a row of 8 bytes */
    fm_image yuyv = {buf, 4, 4, 8, 2};
    ck_assert_int_eq(fm_image_check(&yuyv), FM_OK);
    yuyv.width = 5;
    ck_assert_int_eq(fm_image_check(&yuyv), FM_E_IMAGE);
    fm_image none = {NULL, 8, 4, 8, 1};
    ck_assert_int_eq(fm_image_check(&none), FM_E_IMAGE);
    ck_assert_int_eq(fm_image_check(NULL), FM_E_IMAGE);
    fm_image zero = {buf, 0, 4, 8, 1};
    ck_assert_int_eq(fm_image_check(&zero), FM_E_IMAGE);
}
END_TEST

START_TEST(test_quat_axis_angle_and_matrix)
{
    /* 90 degrees about +Z: q = (cos 45, 0, 0, sin 45); x -> y. */
    float axis[3] = {0, 0, 2}, q[4];
    fm__quat_from_axis_angle(axis, (float)M_PI / 2, q);
    float want_q[4] = {0.70710678f, 0, 0, 0.70710678f};
    assert_vec(q, want_q, 4, TOL);
    float m[9];
    fm__quat_to_mat(q, m);
    float want_m[9] = {0, -1, 0, 1, 0, 0, 0, 0, 1};
    assert_vec(m, want_m, 9, TOL);
    float p[3] = {1, 2, 3}, r[3];
    fm__quat_rotate(q, p, r);
    float want_r[3] = {-2, 1, 3};
    assert_vec(r, want_r, 3, TOL);
    float back[4];
    fm__mat_to_quat(m, back);
    assert_vec(back, want_q, 4, TOL);
    ck_assert_float_eq_tol(fm__quat_angle(q), (float)M_PI / 2, TOL);
}
END_TEST

START_TEST(test_quat_mul_order)
{
    /* a = 90 deg about X, b = 90 deg about Y. (a*b) p = a(b(p)).
     * b maps (0,0,1) -> (1,0,0); a keeps (1,0,0). */
    float ax[3] = {1, 0, 0}, ay[3] = {0, 1, 0}, a[4], b[4], ab[4];
    fm__quat_from_axis_angle(ax, (float)M_PI / 2, a);
    fm__quat_from_axis_angle(ay, (float)M_PI / 2, b);
    fm__quat_mul(a, b, ab);
    float p[3] = {0, 0, 1}, r[3];
    fm__quat_rotate(ab, p, r);
    float want[3] = {1, 0, 0};
    assert_vec(r, want, 3, TOL);
    /* and (b*a) maps (0,0,1) -> a: (0,-1,0) -> b: (0,-1,0) */
    float ba[4];
    fm__quat_mul(b, a, ba);
    fm__quat_rotate(ba, p, r);
    float want2[3] = {0, -1, 0};
    assert_vec(r, want2, 3, TOL);
    /* q * conj(q) = identity */
    float c[4], id[4], one[4] = {1, 0, 0, 0};
    fm__quat_conj(ab, c);
    fm__quat_mul(ab, c, id);
    assert_vec(id, one, 4, TOL);
}
END_TEST

START_TEST(test_quat_normalize)
{
    float q[4] = {-2, 0, 0, 0};
    float n = fm__quat_normalize(q);
    ck_assert_float_eq_tol(n, 2.0f, TOL);
    float want[4] = {1, 0, 0, 0};
    assert_vec(q, want, 4, TOL);
    float z[4] = {0, 0, 0, 0};
    fm__quat_normalize(z);
    assert_vec(z, want, 4, 0);
    float nan4[4] = {NAN, 0, 0, 0};
    fm__quat_normalize(nan4);
    assert_vec(nan4, want, 4, 0);
}
END_TEST

START_TEST(test_rigid_compose_invert)
{
    float az[3] = {0, 0, 1};
    fm__rigid a, b, ab, inv, id;
    fm__quat_from_axis_angle(az, (float)M_PI / 2, a.rot);
    a.trans[0] = 1; a.trans[1] = 2; a.trans[2] = 3;
    b.rot[0] = 1; b.rot[1] = b.rot[2] = b.rot[3] = 0;
    b.trans[0] = 10; b.trans[1] = 0; b.trans[2] = 0;
    fm__rigid_compose(&a, &b, &ab);
    /* a(b(0)) = a((10,0,0)) = Rz90 (10,0,0) + (1,2,3) = (1, 12, 3) */
    float o[3] = {0, 0, 0}, r[3];
    fm__rigid_apply(&ab, o, r);
    float want[3] = {1, 12, 3};
    assert_vec(r, want, 3, 1e-4f);
    fm__rigid_invert(&ab, &inv);
    fm__rigid_apply(&inv, r, r);
    assert_vec(r, o, 3, 1e-4f);
    fm__rigid_compose(&inv, &ab, &id);
    float one[4] = {1, 0, 0, 0};
    assert_vec(id.rot, one, 4, TOL);
    assert_vec(id.trans, o, 3, 1e-4f);
}
END_TEST

START_TEST(test_projection)
{
    fm__camera cam;
    fm__camera_init(&cam, 500.0f, 640, 480);
    ck_assert_float_eq_tol(cam.cx, 319.5f, TOL);
    ck_assert_float_eq_tol(cam.cy, 239.5f, TOL);
    /* (10, 5, -50): u = 319.5 + 500*10/50 = 419.5, v = 239.5 - 500*5/50 = 189.5 */
    float p[3] = {10, 5, -50}, uv[2] = {-1, -1};
    ck_assert_int_eq(fm__project(&cam, p, uv), 1);
    float want[2] = {419.5f, 189.5f};
    assert_vec(uv, want, 2, 1e-4f);
    /* behind the camera: rejected, output untouched */
    float behind[3] = {0, 0, 5}, uv2[2] = {7, 7};
    ck_assert_int_eq(fm__project(&cam, behind, uv2), 0);
    ck_assert_float_eq(uv2[0], 7.0f);
    /* a frontal face at identity rotation: the subject's left (+X) is image right */
    float left_eye[3] = {3, 0, -60};
    fm__project(&cam, left_eye, uv);
    ck_assert(uv[0] > cam.cx);
}
END_TEST

START_TEST(test_blend_points)
{
    /* two points, two expressions */
    float b0[6] = {0, 0, 0, 1, 1, 1};
    float d[12] = {1, 0, 0, 0, 1, 0, /* expr 0 */ 0, 0, 2, 0, 0, -1 /* expr 1 */};
    float coef[2] = {0.5f, 0.25f};
    float out[6];
    fm__blend_points(b0, d, 2, 2, coef, out);
    float want[6] = {0.5f, 0, 0.5f, 1, 1.5f, 0.75f};
    assert_vec(out, want, 6, TOL);
    /* RC(x): 180 degrees about Y maps (x, y, z) -> (-x, y, -z) */
    float ay[3] = {0, 1, 0}, q[4];
    fm__quat_from_axis_angle(ay, (float)M_PI, q);
    fm__reconstruct_rotated(b0, d, 2, 2, coef, q, out);
    float want_r[6] = {-0.5f, 0, -0.5f, -1, 1.5f, -0.75f};
    assert_vec(out, want_r, 6, 1e-5f);
}
END_TEST

static Suite *core_suite(void)
{
    Suite *s = suite_create("rt_core");
    TCase *tc = tcase_create("core");
    tcase_add_test(tc, test_version_and_status);
    tcase_add_test(tc, test_image_check);
    tcase_add_test(tc, test_quat_axis_angle_and_matrix);
    tcase_add_test(tc, test_quat_mul_order);
    tcase_add_test(tc, test_quat_normalize);
    tcase_add_test(tc, test_rigid_compose_invert);
    tcase_add_test(tc, test_projection);
    tcase_add_test(tc, test_blend_points);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(core_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
