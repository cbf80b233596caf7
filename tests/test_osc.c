/* Check suite: OSC 1.0 encoding against hand-computed bytes, the VMC frame
 * bundle decoded by an independent parser, a UDP receiver on loopback, and
 * the expression-name -> ARKit mapping. The fmtrack sources are compiled in
 * directly (tools are not libraries). */
#include <arpa/inet.h>
#include <check.h>
#include <math.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "fmtrack/arkit.c"
#include "fmtrack/osc.c"
#include "fmtrack/track.c"
#include "fmtrack/view.c" /* fmtk_match_expr only: nothing here renders */

START_TEST(test_padding_and_scalars)
{
    uint8_t mem[64];
    fmo_buf b;
    fmo_buf_init(&b, mem, sizeof mem);
    fmo_put_string(&b, "abc"); /* 3 chars + 1 NUL */
    ck_assert_uint_eq(b.len, 4);
    fmo_put_string(&b, "abcd"); /* 4 chars + 4 NULs */
    ck_assert_uint_eq(b.len, 12);
    fmo_put_string(&b, ""); /* one word of NULs */
    ck_assert_uint_eq(b.len, 16);
    fmo_put_int32(&b, -2);
    fmo_put_float32(&b, 1.0f);
    static const uint8_t want[] = {'a', 'b', 'c', 0,   'a',  'b',  'c',  'd',  0,    0,   0, 0,
                                   0,   0,   0,   0,   0xff, 0xff, 0xff, 0xfe, 0x3f, 0x80, 0, 0};
    ck_assert_uint_eq(b.len, sizeof want);
    ck_assert_int_eq(memcmp(mem, want, sizeof want), 0);
    ck_assert_int_eq(b.overflow, 0);
}
END_TEST

START_TEST(test_bundle_bytes)
{
    uint8_t mem[256];
    fmo_buf b;
    fmo_buf_init(&b, mem, sizeof mem);
    fmo_bundle_begin(&b, FMO_TIMETAG_IMMEDIATE);
    fmo_bundle_message(&b, "/VMC/Ext/Blend/Val", "sf", "jawOpen", 0.5);
    fmo_bundle_message(&b, "/VMC/Ext/Blend/Apply", "");
    /* Hand-encoded OSC 1.0. */
    static const uint8_t want[] = {
        '#', 'b', 'u', 'n', 'd', 'l', 'e', 0, 0, 0, 0, 0, 0, 0, 0, 1, /* header, time tag 1 */
        0, 0, 0, 36, /* element 1: 20 + 4 + 8 + 4 bytes */
        '/', 'V', 'M', 'C', '/', 'E', 'x', 't', '/', 'B', 'l', 'e', 'n', 'd', '/', 'V', 'a', 'l',
        0, 0, /* 18 chars -> 20 */
        ',', 's', 'f', 0, 'j', 'a', 'w', 'O', 'p', 'e', 'n', 0, 0x3f, 0, 0, 0, /* 0.5f */
        0, 0, 0, 28, /* element 2: 24 + 4 */
        '/', 'V', 'M', 'C', '/', 'E', 'x', 't', '/', 'B', 'l', 'e', 'n', 'd', '/', 'A', 'p', 'p',
        'l', 'y', 0, 0, 0, 0, /* 20 chars -> 24 */
        ',', 0, 0, 0};
    ck_assert_uint_eq(b.len, sizeof want);
    ck_assert_uint_eq(b.len, 88);
    ck_assert_int_eq(memcmp(mem, want, sizeof want), 0);
}
END_TEST

START_TEST(test_overflow_is_sticky)
{
    uint8_t mem[40];
    fmo_buf b;
    fmo_buf_init(&b, mem, sizeof mem);
    fmo_bundle_begin(&b, FMO_TIMETAG_IMMEDIATE);
    fmo_bundle_message(&b, "/VMC/Ext/Blend/Val", "sf", "jawOpen", 0.5); /* needs 56 */
    ck_assert_int_eq(b.overflow, 1);
    ck_assert_uint_le(b.len, sizeof mem);
    fmo_put_int32(&b, 1);
    ck_assert_int_eq(b.overflow, 1);
    fmo_buf_init(&b, mem, sizeof mem);
    fmo_message(&b, "/x", "q", 1); /* unknown type tag */
    ck_assert_int_eq(b.overflow, 1);
}
END_TEST

/* ---- an independent decoder for the tests -------------------------------- */

static uint32_t rd32(const uint8_t *p)
{
    return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | p[3];
}

static float rdf(const uint8_t *p)
{
    uint32_t u = rd32(p);
    float f;
    memcpy(&f, &u, 4);
    return f;
}

/* Reads an OSC string at *pos within [0, len); returns it or NULL if malformed. */
static const char *rdstr(const uint8_t *d, size_t len, size_t *pos)
{
    size_t start = *pos, e = start;
    while (e < len && d[e])
        e++;
    if (e >= len)
        return NULL;
    size_t next = (e + 4) & ~(size_t)3;
    if (next > len)
        return NULL;
    for (size_t i = e; i < next; i++)
        if (d[i])
            return NULL; /* padding must be zero */
    *pos = next;
    return (const char *)d + start;
}

typedef struct dec_msg {
    char addr[64];
    char types[16];
    char s[64];
    float f[8];
    int32_t i;
} dec_msg;

/* Decode a bundle of flat messages; returns the message count or -1. */
static int decode_bundle(const uint8_t *d, size_t len, dec_msg *out, int cap)
{
    size_t pos = 0;
    const char *tag = rdstr(d, len, &pos);
    if (!tag || strcmp(tag, "#bundle") != 0 || pos + 8 > len)
        return -1;
    if (rd32(d + pos) != 0 || rd32(d + pos + 4) != 1)
        return -1;
    pos += 8;
    int n = 0;
    while (pos < len) {
        if (pos + 4 > len || n >= cap)
            return -1;
        size_t size = rd32(d + pos);
        pos += 4;
        if (size % 4 || pos + size > len)
            return -1;
        size_t end = pos + size, p = pos;
        dec_msg *m = &out[n++];
        memset(m, 0, sizeof *m);
        const char *a = rdstr(d, end, &p), *t = a ? rdstr(d, end, &p) : NULL;
        if (!t || t[0] != ',' || strlen(a) >= sizeof m->addr || strlen(t) >= sizeof m->types)
            return -1;
        strcpy(m->addr, a);
        strcpy(m->types, t + 1);
        int nf = 0;
        for (const char *c = t + 1; *c; c++) {
            if (*c == 's') {
                const char *s = rdstr(d, end, &p);
                if (!s || strlen(s) >= sizeof m->s)
                    return -1;
                strcpy(m->s, s);
            } else if (*c == 'f' || *c == 'i') {
                if (p + 4 > end || nf >= 8)
                    return -1;
                if (*c == 'f')
                    m->f[nf++] = rdf(d + p);
                else
                    m->i = (int32_t)rd32(d + p);
                p += 4;
            } else {
                return -1;
            }
        }
        if (p != end)
            return -1;
        pos = end;
    }
    return n;
}

static const dec_msg *find_msg(const dec_msg *m, int n, const char *addr, const char *s)
{
    for (int i = 0; i < n; i++)
        if (strcmp(m[i].addr, addr) == 0 && (!s || strcmp(m[i].s, s) == 0))
            return &m[i];
    return NULL;
}

START_TEST(test_vmc_convert)
{
    /* Yaw of 30 degrees about the face's +Y: (w, x, y, z) = (c, 0, s, 0). */
    float c = cosf(0.2617994f), s = sinf(0.2617994f);
    float rot[4] = {c, 0, s, 0}, trans[3] = {5, -3, -50}, pos[3], q[4];
    fmo_vmc_convert(rot, trans, pos, q);
    ck_assert_float_eq_tol(q[0], 0, 1e-6f);
    ck_assert_float_eq_tol(q[1], -s, 1e-6f); /* Unity y flips with the X mirror */
    ck_assert_float_eq_tol(q[2], 0, 1e-6f);
    ck_assert_float_eq_tol(q[3], c, 1e-6f);
    ck_assert_float_eq_tol(pos[0], -0.05f, 1e-6f);
    ck_assert_float_eq_tol(pos[1], -0.03f, 1e-6f);
    ck_assert_float_eq_tol(pos[2], 0.10f, 1e-6f); /* 10 cm closer than the rest at 60 cm */
    /* Pitch about X is unchanged by an X mirror. */
    float rx[4] = {c, s, 0, 0};
    fmo_vmc_convert(rx, trans, pos, q);
    ck_assert_float_eq_tol(q[0], s, 1e-6f);
    ck_assert_float_eq_tol(q[3], c, 1e-6f);
}
END_TEST

static int udp_receiver(uint16_t *port)
{
    int fd = socket(AF_INET, SOCK_DGRAM, 0);
    ck_assert_int_ge(fd, 0);
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    ck_assert_int_eq(bind(fd, (struct sockaddr *)&a, sizeof a), 0);
    socklen_t al = sizeof a;
    ck_assert_int_eq(getsockname(fd, (struct sockaddr *)&a, &al), 0);
    *port = ntohs(a.sin_port);
    return fd;
}

static ssize_t udp_recv(int fd, uint8_t *buf, size_t cap)
{
    struct pollfd p = {fd, POLLIN, 0};
    ck_assert_int_eq(poll(&p, 1, 5000), 1);
    return recv(fd, buf, cap, 0);
}

START_TEST(test_vmc_over_udp)
{
    uint16_t port;
    int rfd = udp_receiver(&port);
    fmo_sender snd;
    char err[256], hp[64];
    snprintf(hp, sizeof hp, "127.0.0.1:%u", (unsigned)port);
    ck_assert_msg(fmo_sender_open(&snd, hp, err, sizeof err) == 0, "%s", err);

    const char *names[2] = {"eyeBlinkLeft", "jawOpen"};
    float vals[2] = {0.25f, 0.75f};
    fmo_vmc_frame f = {1, 1.5, {1, 0, 0, 0}, {1, 2, -60}, 2, names, vals};
    uint8_t mem[4096], got[4096];
    fmo_buf b;
    fmo_buf_init(&b, mem, sizeof mem);
    fmo_vmc_bundle(&b, &f);
    ck_assert_int_eq(b.overflow, 0);
    ck_assert_int_eq(fmo_sender_send(&snd, mem, b.len), 0);
    ssize_t n = udp_recv(rfd, got, sizeof got);
    ck_assert_int_eq((int)n, (int)b.len);
    ck_assert_int_eq(memcmp(got, mem, b.len), 0);

    dec_msg m[16];
    int nm = decode_bundle(got, (size_t)n, m, 16);
    ck_assert_int_eq(nm, 7); /* OK, T, Root, Head, 2 x Val, Apply */
    const dec_msg *ok = find_msg(m, nm, "/VMC/Ext/OK", NULL);
    ck_assert_ptr_nonnull(ok);
    ck_assert_int_eq(ok->i, 1);
    const dec_msg *t = find_msg(m, nm, "/VMC/Ext/T", NULL);
    ck_assert_ptr_nonnull(t);
    ck_assert_float_eq_tol(t->f[0], 1.5f, 1e-6f);
    const dec_msg *head = find_msg(m, nm, "/VMC/Ext/Bone/Pos", "Head");
    ck_assert_ptr_nonnull(head);
    ck_assert_str_eq(head->types, "sfffffff");
    ck_assert_float_eq_tol(head->f[6], 1.0f, 1e-6f); /* qw */
    const dec_msg *root = find_msg(m, nm, "/VMC/Ext/Root/Pos", "root");
    ck_assert_ptr_nonnull(root);
    ck_assert_float_eq_tol(root->f[0], -0.01f, 1e-6f);
    ck_assert_float_eq_tol(root->f[1], 0.02f, 1e-6f);
    ck_assert_float_eq_tol(root->f[2], 0.0f, 1e-6f);
    const dec_msg *jaw = find_msg(m, nm, "/VMC/Ext/Blend/Val", "jawOpen");
    ck_assert_ptr_nonnull(jaw);
    ck_assert_float_eq_tol(jaw->f[0], 0.75f, 1e-6f);
    ck_assert_str_eq(m[nm - 1].addr, "/VMC/Ext/Blend/Apply"); /* Apply comes last */

    /* A lost frame: no pose, no values, OK = 0. */
    f.tracked = 0;
    fmo_buf_init(&b, mem, sizeof mem);
    fmo_vmc_bundle(&b, &f);
    ck_assert_int_eq(fmo_sender_send(&snd, mem, b.len), 0);
    n = udp_recv(rfd, got, sizeof got);
    nm = decode_bundle(got, (size_t)n, m, 16);
    ck_assert_int_eq(nm, 3);
    ck_assert_int_eq(find_msg(m, nm, "/VMC/Ext/OK", NULL)->i, 0);
    ck_assert_ptr_null(find_msg(m, nm, "/VMC/Ext/Bone/Pos", NULL));
    fmo_sender_close(&snd);
    close(rfd);
}
END_TEST

START_TEST(test_sender_bad_address)
{
    fmo_sender s;
    char err[256];
    ck_assert_int_eq(fmo_sender_open(&s, "localhost", err, sizeof err), -1);
    ck_assert_ptr_nonnull(strstr(err, "HOST:PORT"));
    ck_assert_int_eq(fmo_sender_open(&s, "127.0.0.1:99999", err, sizeof err), -1);
    ck_assert_ptr_nonnull(strstr(err, "port"));
    ck_assert_int_eq(fmo_sender_open(&s, "127.0.0.1:x", err, sizeof err), -1);
}
END_TEST

START_TEST(test_arkit_names)
{
    int t[2];
    ck_assert_int_eq(fmk_lookup("eyeBlink_L", t), 1);
    ck_assert_str_eq(fmk_arkit_names[t[0]], "eyeBlinkLeft");
    ck_assert_int_eq(fmk_lookup("mouthSmile_R", t), 1);
    ck_assert_str_eq(fmk_arkit_names[t[0]], "mouthSmileRight");
    ck_assert_int_eq(fmk_lookup("jawOpen", t), 1);
    ck_assert_str_eq(fmk_arkit_names[t[0]], "jawOpen");
    ck_assert_int_eq(fmk_lookup("JawOpen", t), 1); /* VRM perfect-sync capitalization */
    ck_assert_int_eq(fmk_lookup("eyeBlinkRight", t), 1);
    ck_assert_str_eq(fmk_arkit_names[t[0]], "eyeBlinkRight");
    ck_assert_int_eq(fmk_lookup("browInnerUp_R", t), 1);
    ck_assert_str_eq(fmk_arkit_names[t[0]], "browInnerUp");
    ck_assert_int_eq(fmk_lookup("BrowsU_C", t), 1);
    ck_assert_str_eq(fmk_arkit_names[t[0]], "browInnerUp");
    ck_assert_int_eq(fmk_lookup("Sneer", t), 2);
    ck_assert_str_eq(fmk_arkit_names[t[0]], "noseSneerLeft");
    ck_assert_str_eq(fmk_arkit_names[t[1]], "noseSneerRight");
    ck_assert_int_eq(fmk_lookup("JawChew", t), 0);
    ck_assert_int_eq(fmk_lookup("smile", t), 0);
    ck_assert_int_eq(fmk_lookup("_L", t), 0);
    ck_assert_int_eq(fmk_lookup("", t), 0);

    /* ICT-style set: 53 names, browInnerUp and cheekPuff split into sides. */
    const char *ict[] = {"browInnerUp_L", "browInnerUp_R", "cheekPuff_L", "cheekPuff_R",
                         "eyeBlink_L",    "eyeBlink_R",    "jawOpen",     "bogus"};
    fmk_map m;
    ck_assert_int_eq(fmk_map_build(&m, ict, 8), 5);
    float e[8] = {0.2f, 0.6f, 1.0f, 0.0f, 0.9f, 0.1f, 1.5f, 0.7f};
    const char *on[FMK_N_ARKIT];
    float ov[FMK_N_ARKIT];
    int n = fmk_map_apply(&m, e, on, ov);
    ck_assert_int_eq(n, 5);
    /* ARKit order: eyeBlinkLeft, eyeBlinkRight, jawOpen, browInnerUp, cheekPuff. */
    ck_assert_str_eq(on[0], "eyeBlinkLeft");
    ck_assert_float_eq_tol(ov[0], 0.9f, 1e-6f);
    ck_assert_str_eq(on[1], "eyeBlinkRight");
    ck_assert_str_eq(on[2], "jawOpen");
    ck_assert_float_eq_tol(ov[2], 1.0f, 1e-6f); /* clamped */
    ck_assert_str_eq(on[3], "browInnerUp");
    ck_assert_float_eq_tol(ov[3], 0.4f, 1e-6f); /* mean of both sides */
    ck_assert_str_eq(on[4], "cheekPuff");
    ck_assert_float_eq_tol(ov[4], 0.5f, 1e-6f);

    /* All 52 ARKit names map to themselves, and every _L/_R spelling too. */
    const char *all[FMK_N_ARKIT];
    for (int i = 0; i < FMK_N_ARKIT; i++)
        all[i] = fmk_arkit_names[i];
    ck_assert_int_eq(fmk_map_build(&m, all, FMK_N_ARKIT), FMK_N_ARKIT);
    for (int i = 0; i < FMK_N_ARKIT; i++) {
        ck_assert_int_eq(m.n_src[i], 1);
        ck_assert_int_eq(m.src[i][0], i);
    }
}
END_TEST

START_TEST(test_avatar_name_matching)
{
    /* The tracking model (ICT-style names) drives an avatar with Face Cap /
     * ARKit / Faceshift names. */
    const char *from[] = {"browInnerUp_L", "browInnerUp_R", "eyeBlink_L", "jawOpen", "Sneer"};
    const float w[] = {0.2f, 0.6f, 0.9f, 0.5f, 0.3f};
    const char to[][FMF_NAME_MAX] = {"browInnerUp", "eyeBlinkLeft", "JAWOPEN", "noseSneer_R",
                                     "tongueOut", "browInnerUp_L"};
    float out[6];
    ck_assert_int_eq(fmtk_match_expr(from, 5, w, to, 6, out), 5);
    ck_assert_float_eq_tol(out[0], 0.4f, 1e-6f); /* mean of both sides */
    ck_assert_float_eq_tol(out[1], 0.9f, 1e-6f); /* eyeBlink_L == eyeBlinkLeft */
    ck_assert_float_eq_tol(out[2], 0.5f, 1e-6f); /* same name, any case */
    ck_assert_float_eq_tol(out[3], 0.3f, 1e-6f); /* Sneer drives both sides */
    ck_assert_float_eq(out[4], 0.0f); /* nothing drives it */
    ck_assert_float_eq_tol(out[5], 0.2f, 1e-6f); /* an exact name wins over the ARKit mean */
}
END_TEST

START_TEST(test_credit_font)
{
    /* The credit line paints pixels and stays inside the image. */
    enum { TW = 120, TH = 12 };
    static unsigned char rgb[TW * TH * 3];
    static const unsigned char white[3] = {255, 255, 255};
    memset(rgb, 0, sizeof rgb);
    fmtk_draw_text(rgb, TW, TH, 2, 2, 1, "model by Face Cap", white);
    int lit = 0;
    for (size_t i = 0; i < sizeof rgb; i += 3)
        lit += rgb[i] == 255;
    ck_assert_int_gt(lit, 80);
    ck_assert_int_lt(lit, TW * TH / 2);
    fmtk_draw_text(rgb, TW, TH, TW - 3, TH - 3, 3, "Cap", white); /* clipped, no overrun */
}
END_TEST

int main(void)
{
    Suite *s = suite_create("osc");
    TCase *tc = tcase_create("core");
    tcase_add_test(tc, test_padding_and_scalars);
    tcase_add_test(tc, test_bundle_bytes);
    tcase_add_test(tc, test_overflow_is_sticky);
    tcase_add_test(tc, test_vmc_convert);
    tcase_add_test(tc, test_vmc_over_udp);
    tcase_add_test(tc, test_sender_bad_address);
    tcase_add_test(tc, test_arkit_names);
    tcase_add_test(tc, test_avatar_name_matching);
    tcase_add_test(tc, test_credit_font);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
